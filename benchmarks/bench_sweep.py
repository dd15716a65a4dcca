"""Sweeps: what Ray costs per case against the local process pool, and cases/s on the quick
protocol with 1 and 2 workers (figures in docs/sweeps.md).

Run: .venv/bin/python benchmarks/bench_sweep.py [--engine msd] [--tasks 200] [--workers 1 2]
     [--skip-protocol]
- overhead: ``--tasks`` tasks that do nothing, through springmesh.cases.backends, after the
  backend has started (its start-up timed apart): the seconds each case costs on top of its
  own work.
- protocol: the quick protocol's cases (reproduce's selection) on ``--engine``, run by
  reproduce.protocol.run_cases into a fresh folder per run, every backend and worker count.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from springmesh.cases import backends
from springmesh.reproduce.protocol import quick_cases, run_cases


def nothing(item: int) -> int:
    return item


def _overhead(backend: str, workers: int, tasks: int) -> tuple[float, float]:
    """(start-up seconds, seconds per task)."""
    t0 = time.perf_counter()
    if backend == "ray":
        import ray

        backends.ray_init(workers, None)
        backends.run_tasks(nothing, [0] * workers * 4, _ignore, _ignore, "ray", workers)
        start = time.perf_counter() - t0
        t1 = time.perf_counter()
        backends.run_tasks(nothing, list(range(tasks)), _ignore, _ignore, "ray", workers)
        per = (time.perf_counter() - t1) / tasks
        ray.shutdown()
        return start, per
    # The local pool starts its processes inside each call: time a small call, then a big one,
    # and take the difference as the per-task cost.
    backends.run_tasks(nothing, [0] * workers, _ignore, _ignore, "local", workers)
    start = time.perf_counter() - t0
    t1 = time.perf_counter()
    backends.run_tasks(nothing, list(range(tasks)), _ignore, _ignore, "local", workers)
    return start, (time.perf_counter() - t1 - start) / tasks


def _ignore(*_: object) -> None:
    pass


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--engine", default="msd")
    ap.add_argument("--tasks", type=int, default=200)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--skip-protocol", action="store_true")
    args = ap.parse_args()
    print("| backend | workers | start-up [s] | per case [ms] |\n|---|---|---|---|")
    for backend in ("local", "ray"):
        for w in args.workers:
            start, per = _overhead(backend, w, args.tasks)
            print(f"| {backend} | {w} | {start:.2f} | {per * 1e3:.2f} |", flush=True)
    if args.skip_protocol:
        return
    cases = quick_cases(args.engine)
    print(f"\nquick protocol on {args.engine}: {len(cases)} cases\n")
    print("| backend | workers | wall [s] | cases/s | ratio to local, 1 worker |")
    print("|---|---|---|---|---|")
    base = None
    for w in args.workers:
        for backend in ("local", "ray"):
            with tempfile.TemporaryDirectory() as out:
                t0 = time.perf_counter()
                run_cases(cases, out, workers=w, progress=False, backend=backend)
                wall = time.perf_counter() - t0
            base = base or wall
            row = [backend, w, f"{wall:.1f}", f"{len(cases) / wall:.2f}", f"{base / wall:.2f}"]
            print("| " + " | ".join(map(str, row)) + " |", flush=True)


if __name__ == "__main__":
    main()
