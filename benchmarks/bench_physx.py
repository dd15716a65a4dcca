"""Steps per second of the PhysX realization, and the time to build the scene.

Run: .venv/bin/python benchmarks/bench_physx.py [--cells 10 20 50 100] [--steps 100]
Grids of C x C cells on 20 x 20 m (the paper's protocol mesh), spring and configurable
joints, without and with a 10 kg cube of edge 4 m dropped at the centre, "unity" profile.
Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import time

import springmesh as sm
from springmesh.engines import build
from springmesh.scene import Box, Scene


def measure(cells: int, joint: str, cube: bool, steps: int, profile: str) -> tuple[float, float]:
    top = sm.grid((cells, cells), size=(20, 20))
    mat = sm.Material(joint=joint, spring_model="unity", freeze_rotation=False)
    scene = Scene(top, mat, (Box(edge=4, mass=10),) if cube else ())
    t0 = time.perf_counter()
    sim = build(scene, profile=profile)
    build_s = time.perf_counter() - t0
    sim.step(20)  # warm-up: the cube lands, contacts form
    t0 = time.perf_counter()
    sim.step(steps)
    sim.node_positions()
    return steps / (time.perf_counter() - t0), build_s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, nargs="+", default=[10, 20, 50, 100])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--profile", default="unity")
    args = ap.parse_args()
    print(f"profile: {args.profile}, dt = 0.01 s (real time = 100 steps/s)\n")
    print("| cells | nodes | links | joint | cube | build [s] | steps/s | real-time factor |")
    print("|---|---|---|---|---|---|---|---|")
    for c in args.cells:
        top = sm.grid((c, c), size=(20, 20))
        for joint in ("spring", "configurable"):
            for cube in (False, True):
                sps, build_s = measure(c, joint, cube, args.steps, args.profile)
                row = [f"{c}x{c}", top.n_nodes, top.n_links, joint, "yes" if cube else "no"]
                row += [f"{build_s:.2f}", f"{sps:.0f}", f"{sps / 100:.2f}"]
                print("| " + " | ".join(map(str, row)) + " |", flush=True)


if __name__ == "__main__":
    main()
