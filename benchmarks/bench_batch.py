"""Many small scenes stepped together (springmesh.batch): aggregate node-steps per second.

Run: .venv/bin/python benchmarks/bench_batch.py [--engine msd] [--scenes 1 16 256]
     [--workers 1 2] [--steps 20]
Each scene: 20 x 20 cells on 20 x 20 m, Unity Spring Joints (rotation frozen), a 1 kg cube of
edge 4 m, timed over --steps after 50 in which the cube lands.
"""

from __future__ import annotations

import argparse
import time

import springmesh as sm
from springmesh.batch import Batch
from springmesh.scene import Box, Scene


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--engine", default="msd")
    ap.add_argument("--scenes", type=int, nargs="+", default=[1, 16, 256])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--steps", type=int, default=20)
    args = ap.parse_args()
    top = sm.grid((20, 20), size=(20, 20))
    scene = Scene(top, sm.Material(freeze_rotation=True), (Box(edge=4, mass=1),))
    print(f"engine {args.engine}; 20 x 20 cells ({top.n_nodes} nodes) a scene\n")
    print("| scenes | workers | batch steps/s | node-steps/s | ratio to 1 worker |")
    print("|---|---|---|---|---|")
    for count in args.scenes:
        base = None
        for w in args.workers:
            with Batch([scene] * count, args.engine, workers=w) as batch:
                batch.step(50)  # the cubes land
                t0 = time.perf_counter()
                batch.step(args.steps)
                sps = args.steps / (time.perf_counter() - t0)
            base = base or sps
            row = [count, w, f"{sps:.1f}", f"{sps * count * top.n_nodes:.3g}", f"{sps / base:.2f}"]
            print("| " + " | ".join(map(str, row)) + " |", flush=True)


if __name__ == "__main__":
    main()
