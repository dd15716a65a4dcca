"""msd gives the same bytes in every process: compiled here, loaded from numba's cache, or
compiled in another order (docs/msd.md, "The same answer in every process")."""

import os
import subprocess
import sys

SCRIPT = """
import hashlib, sys
import numpy as np
import springmesh as sm
from springmesh import engines
from springmesh.scene import Box, Scene

for joint in sys.argv[1:]:
    top = sm.grid((6, 6), size=(3, 3))
    scene = Scene(top, sm.Material(joint=joint), (Box(edge=1.0, mass=1.0),))
    sim = engines.build(scene, "msd")
    sim.step(120)  # the box falls, lands and presses: contacts, friction, Newton and CG
    s = sim.state()
    data = [s.node_positions, s.node_velocities, s.object_poses, s.object_velocities]
    print(joint, hashlib.sha256(b"".join(a.tobytes() for a in data)).hexdigest())
"""


def _run(cache: str, *joints: str) -> subprocess.Popen:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    return subprocess.Popen(
        [sys.executable, "-c", SCRIPT, *joints], env=env, stdout=subprocess.PIPE, text=True
    )


def _digests(proc: subprocess.Popen) -> dict[str, str]:
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0
    return dict(line.split() for line in out.splitlines())


def test_fresh_compiles_in_either_order_and_a_warm_cache_give_the_same_bytes(tmp_path):
    a, b = str(tmp_path / "a"), str(tmp_path / "b")
    # two processes that compile everything, in opposite orders, side by side
    first, second = _run(a, "spring", "configurable"), _run(b, "configurable", "spring")
    fresh_a, fresh_b = _digests(first), _digests(second)
    assert os.listdir(a), "the first process wrote no cache"
    warm = _digests(_run(a, "spring", "configurable"))  # loads what the first compiled
    assert set(fresh_a) == {"spring", "configurable"}
    assert fresh_a == fresh_b == warm
