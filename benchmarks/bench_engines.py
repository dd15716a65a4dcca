"""Steps per second of each engine on the same workloads, in one process, one after another.

Run: .venv/bin/python benchmarks/bench_engines.py [--workload grids|paper|fig4|scale]
     [--engines physx msd] [--cells 10 20 50 100] [--steps 100] [--option physx:profile=accurate]

- grids (default): C x C cells on 20 x 20 m (the paper's protocol mesh), Spring and
  Configurable Joints, without and with a 10 kg cube of edge 4 m dropped at the centre, timed
  after a warm-up of 20 steps in which the cube lands.
- paper: the paper's workload, 50 x 50 cells on 20 x 20 m, k = 10, c = 1, 0.01 kg nodes,
  radius = spacing, a 10 kg cube of edge 4 m, dt = 0.01: Spring Joints (Unity's, rotation
  frozen as in the SJ bed) and Configurable Joints, timed over --steps after 100 steps (the
  cube has landed).
- fig4: the Fig. 4 cloth, 10 x 10 cells on 5 m held along one edge, k = 1000, c = 100, under
  gravity: steps/s over --steps from rest, and whether it stayed finite (the tip's sag).
- scale: --cells C gives C x C cells (1000: about a million nodes and 4 M links), no load,
  gravity on the nodes: build time, steps/s over --steps, and bytes per link of the process's
  peak memory.
Prints a Markdown table with each engine's ratio to the first engine on the same workload
(machines are noisy: compare within one run only).
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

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


def paper(joint: str, steps: int, engine: str, options: dict[str, Any]) -> dict[str, Any]:
    top = sm.grid((50, 50), size=(20, 20))
    extra = {"freeze_rotation": True} if joint == "spring" else {}
    mat = sm.Material(joint=joint, spring_model="unity", **extra)
    sim = build(Scene(top, mat, (Box(edge=4, mass=10),)), engine, options)
    sim.step(100)  # the cube lands
    t0 = time.perf_counter()
    sim.step(steps)
    sim.state()
    return {"steps/s": steps / (time.perf_counter() - t0)}


def fig4(joint: str, steps: int, engine: str, options: dict[str, Any]) -> dict[str, Any]:
    top = sm.grid((10, 10), size=(5, 5))
    mat = sm.Material(joint=joint, k=1000.0, c=100.0, fixed="edge-xmin", node_gravity=True)
    sim = build(Scene(top, mat), engine, options)
    t0 = time.perf_counter()
    sim.step(steps)
    pos = sim.state().node_positions
    tip = np.isclose(top.positions[:, 0], top.positions[:, 0].max())
    sag = float(-(pos[tip, 2] - top.positions[tip, 2]).mean())
    return {"steps/s": steps / (time.perf_counter() - t0), "tip sag [m]": f"{sag:.4f}"}


def scale(cells: int, steps: int, engine: str, options: dict[str, Any]) -> dict[str, Any]:
    import resource

    top = sm.grid((cells, cells), size=(cells, cells))
    mat = sm.Material(spring_model="axial", node_gravity=True)
    t0 = time.perf_counter()
    sim = build(Scene(top, mat), engine, options)
    sim.step(1)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    sim.step(steps)
    sps = steps / (time.perf_counter() - t0)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    return {
        "nodes": top.n_nodes, "links": top.n_links, "build+1 step [s]": f"{build_s:.1f}",
        "steps/s": sps, "peak bytes/link": f"{peak / top.n_links:.0f}",
    }  # fmt: skip


def _table(rows: list[tuple[str, str, dict[str, Any]]], first: str) -> None:
    keys = list(rows[0][2])
    print("| workload | engine | " + " | ".join(keys) + f" | ratio to {first} |")
    print("|---" * (len(keys) + 3) + "|")
    base: dict[str, float] = {}
    for name, engine, r in rows:
        base.setdefault(name, r["steps/s"])
        cells = [f"{v:.1f}" if isinstance(v, float) else str(v) for v in r.values()]
        ratio = r["steps/s"] / base[name]
        print(f"| {name} | {engine} | " + " | ".join(cells) + f" | {ratio:.2f} |", flush=True)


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
    ap.add_argument("--workload", default="grids", choices=("grids", "paper", "fig4", "scale"))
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
    if args.workload != "grids":
        rows = []
        for variant in args.cells if args.workload == "scale" else ("spring", "configurable"):
            for e in args.engines:
                run = {"paper": paper, "fig4": fig4, "scale": scale}[args.workload]
                name = f"{args.workload} {variant}"
                rows.append((name, e, run(variant, args.steps, e, opts[e])))
        _table(rows, args.engines[0])
        return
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
