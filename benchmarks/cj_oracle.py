"""Every engine against the Configurable Joint oracle, as the Markdown table in docs/oracle.md:
each scene run to rest (1 mm/s, or 0.1 mm/s without a cube, at most 60 s) and its D_mean
set against the oracle's, with the oracle's own cost.

    .venv/bin/python benchmarks/cj_oracle.py [--engine msd ...]
"""

from __future__ import annotations

import argparse
import time

import springmesh as sm
from springmesh import engines, oracle
from springmesh.errors import SimulationError
from springmesh.experiment import run_scene
from springmesh.reproduce import protocol
from springmesh.rest import RestCriterion
from springmesh.scene import Box, Scene

VARIANTS = [
    ("msd", None),
    ("physx", None),
    ("physx", {"profile": "accurate"}),
    ("mujoco", None),
]


def scenes() -> list[tuple[str, Scene, str]]:
    """(name, scene, the oracle's load) for each scene measured."""
    sheet = sm.grid((6, 6), size=(4, 4))
    cj = dict(joint="configurable")
    return [
        ("6x6 sheet under its weight (100 g nodes)",
         Scene(sheet, sm.Material(**cj, node_gravity=True, node_mass=0.1)), "guided"),
        ("6x6 cantilever (10 g nodes)",
         Scene(sheet, sm.Material(**cj, node_gravity=True, node_mass=0.01, fixed="edge-xmin")),
         "guided"),
        ("6x6, 2 kg cube, frictionless",
         Scene(sheet, sm.Material(**cj, friction=0.0), (Box(edge=1.5, mass=2.0, friction=0.0),)),
         "free"),
        ("6x6, 2 kg cube, friction 0.6",
         Scene(sheet, sm.Material(**cj), (Box(edge=1.5, mass=2.0),)), "guided"),
        ("paper CJ, 10 cells, 10 kg, 4 m cube",
         protocol.build_scene(protocol.Case("cj", 10, 10.0, 4.0)), "guided"),
        ("paper CJ, 20 cells, 10 kg, 4 m cube",
         protocol.build_scene(protocol.Case("cj", 20, 10.0, 4.0)), "guided"),
    ]  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", action="append", help="engines (default: all available)")
    args = ap.parse_args()
    variants = [
        (e, o) for e, o in VARIANTS
        if engines.available(e) and (not args.engine or e in args.engine)
    ]  # fmt: skip
    names = [e if o is None else f"{e} {o['profile']}" for e, o in variants]
    print("| scene | oracle D_mean [m] (load, Newton steps, s) | " + " | ".join(names) + " |")
    print("|---" * (2 + len(names)) + "|")
    for name, scene, load in scenes():
        t = time.perf_counter()
        o = oracle.solve(scene, load=load)
        cost = time.perf_counter() - t
        cells = []
        for engine, options in variants:
            speed = 1e-3 if scene.objects else 1e-4
            try:
                result, _ = run_scene(
                    scene, engine, options, RestCriterion(speed=speed, max_time=60)
                )
            except SimulationError as e:
                cells.append(f"failed: {str(e).split(':')[0]}")
                continue
            note = "" if result.settled else " (n/s)"
            cells.append(f"{result.d_mean:.4f} ({result.d_mean / o.d_mean - 1:+.2%}){note}")
        print(
            f"| {name} | {o.d_mean:.4f} ({load}, {o.iterations}, {cost:.1f}) | "
            + " | ".join(cells) + " |",
            flush=True,
        )  # fmt: skip


if __name__ == "__main__":
    main()
