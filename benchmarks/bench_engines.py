"""Steps per second of each engine on the same workloads, in one process, pinned to one core:
a Markdown table for docs/benchmarks.md. The workloads are ``springmesh.bench``'s (also
behind ``springmesh bench``).

Run: .venv/bin/python benchmarks/bench_engines.py [--workload paper|fig4|grids|scale]
     [--engines physx mujoco msd] [--cells 10 20 50] [--steps 100]
     [--option mujoco:substeps=1]

Each row has the engine's ratio to the first engine on the same case (machines are noisy:
compare within one run only).
"""

from __future__ import annotations

import argparse
from typing import Any

from springmesh import bench
from springmesh.cli.options import parse_engine_assignments
from springmesh.engines import ENGINES


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workload", default="paper", choices=bench.WORKLOADS)
    ap.add_argument("--engines", nargs="+", default=list(ENGINES), choices=ENGINES)
    ap.add_argument("--cells", type=int, nargs="+", default=None)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--option", action="append", default=[], help="ENGINE:KEY=VALUE")
    args = ap.parse_args()
    cpu = bench.one_core()
    print(f"workload {args.workload}, {args.steps} steps, CPU {cpu}; dt = 0.01 s\n")
    header: list[str] = []

    def show(row: dict[str, Any]) -> None:
        if not header:
            header.extend(k for k in row if k not in ("case", "engine", "ratio"))
            print("| case | engine | " + " | ".join(header) + " | ratio |")
            print("|---" * (len(header) + 3) + "|")
        cells = [
            f"{row[k]:.3g}" if isinstance(row.get(k), float) else str(row.get(k, ""))
            for k in header
        ]
        ratio = f"{row['ratio']:.2f}" if "ratio" in row else row.get("note", "")
        print(f"| {row['case']} | {row['engine']} | " + " | ".join(cells) + f" | {ratio} |")

    options = parse_engine_assignments("--option", args.option)
    bench.run(args.workload, args.engines, args.steps, args.cells, options, show)


if __name__ == "__main__":
    main()
