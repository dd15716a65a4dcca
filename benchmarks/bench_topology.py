"""Build time and memory of large topologies (the 1000 x 1000-node grid target).

Run: .venv/bin/python benchmarks/bench_topology.py [--nodes 1000]
Prints one row per topology: nodes, links, build seconds (best of 3), array memory (MB) and
peak resident memory of the process (MB).
"""

from __future__ import annotations

import argparse
import resource
import time

from springmesh.topology import beehive, grid, multilayer
from springmesh.topology._base import ARRAY_FIELDS


def array_mb(top) -> float:
    return sum(getattr(top, f).nbytes for f in ARRAY_FIELDS) / 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--nodes", type=int, default=1000, help="nodes per side of the largest grid")
    args = ap.parse_args()
    c = args.nodes - 1
    cases = {
        f"grid {args.nodes}x{args.nodes} nodes": lambda: grid((c, c)),
        f"beehive paper {c}x{c} cells": lambda: beehive((c, c)),
        f"multilayer 3 x {args.nodes // 2}^2 nodes": lambda: multilayer(
            (args.nodes // 2 - 1, args.nodes // 2 - 1), layers=3
        ),
    }
    print(f"{'topology':36s} {'nodes':>9s} {'links':>9s} {'build s':>8s} {'arrays MB':>9s}")
    for name, build in cases.items():
        best = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            top = build()
            best = min(best, time.perf_counter() - t0)
        print(f"{name:36s} {top.n_nodes:9d} {top.n_links:9d} {best:8.2f} {array_mb(top):9.1f}")
        del top
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory: {peak:.0f} MB")


if __name__ == "__main__":
    main()
