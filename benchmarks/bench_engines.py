"""Steps per second of each engine on the same workloads, in one process, one after another.

Run: .venv/bin/python benchmarks/bench_engines.py [--engines physx ...] [--cells 10 20 50 100]
     [--steps 100] [--option physx:profile=accurate]
Grids of C x C cells on 20 x 20 m (the paper's protocol mesh), Spring and Configurable
Joints, without and with a 10 kg cube of edge 4 m dropped at the centre, timed after a
warm-up in which the cube lands. Prints a Markdown table with each engine's ratio to the
first engine on the same workload (machines are noisy: compare within one run only).
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import springmesh as sm
from springmesh.engines import ENGINES, build, make_options
from springmesh.scene import Box, Scene


def measure(
    cells: int, joint: str, cube: bool, steps: int, engine: str, options: dict[str, Any]
) -> tuple[float, float]:
    top = sm.grid((cells, cells), size=(20, 20))
    mat = sm.Material(joint=joint, spring_model="unity", freeze_rotation=False)
    scene = Scene(top, mat, (Box(edge=4, mass=10),) if cube else ())
    t0 = time.perf_counter()
    sim = build(scene, engine, options)
    build_s = time.perf_counter() - t0
    sim.step(20)  # warm-up: the cube lands, contacts form
    t0 = time.perf_counter()
    sim.step(steps)
    sim.state()
    return steps / (time.perf_counter() - t0), build_s


def _options(items: list[str]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        engine, _, kv = item.partition(":")
        key, _, value = kv.partition("=")
        try:
            out.setdefault(engine, {})[key] = json.loads(value)
        except json.JSONDecodeError:
            out.setdefault(engine, {})[key] = value
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--engines", nargs="+", default=list(ENGINES), choices=ENGINES)
    ap.add_argument("--cells", type=int, nargs="+", default=[10, 20, 50, 100])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--option", action="append", default=[], help="ENGINE:KEY=VALUE")
    args = ap.parse_args()
    opts = _options(args.option)
    for e in args.engines:
        opts[e] = make_options(e, opts.get(e)).to_dict()
    names = ", ".join(f"{e} {opts[e]}" for e in args.engines)
    print(f"engines: {names}; dt = 0.01 s (real time = 100 steps/s)\n")
    print("| cells | nodes | links | joint | cube | engine | build [s] | steps/s | "
          f"real-time factor | ratio to {args.engines[0]} |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for c in args.cells:
        top = sm.grid((c, c), size=(20, 20))
        for joint in ("spring", "configurable"):
            for cube in (False, True):
                base = None
                for e in args.engines:
                    sps, build_s = measure(c, joint, cube, args.steps, e, opts[e])
                    base = base or sps
                    row = [f"{c}x{c}", top.n_nodes, top.n_links, joint, "yes" if cube else "no"]
                    row += [e, f"{build_s:.2f}", f"{sps:.0f}", f"{sps / 100:.2f}"]
                    row.append(f"{sps / base:.2f}")
                    print("| " + " | ".join(map(str, row)) + " |", flush=True)


if __name__ == "__main__":
    main()
