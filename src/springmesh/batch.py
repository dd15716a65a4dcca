"""Many independent simulations stepped together: environments for learning, parameter
studies on one machine. Engine-agnostic: a batch is a list of Simulations built as usual.

Each step call advances every simulation by n steps, on ``workers`` threads. Threads help as
far as an engine releases Python's GIL while it steps: msd makes its n steps in one compiled
call that does; ``springmesh bench --workload batch`` measures what 1 and 2 cores give
(docs/benchmarks.md). Each simulation's answer is its own, whatever the number of workers.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

from springmesh import engines
from springmesh.engines.protocol import Simulation, State
from springmesh.errors import ParameterError, check_int
from springmesh.scene import Scene

MAX_WORKERS = 64
T = TypeVar("T")


class Workers:
    """``workers`` threads (None: the cores; never more than the items) over ``items`` indices,
    each thread taking every workers-th index: fewer hand-offs than one task per item. What
    each thread runs is the caller's; the results come back in index order."""

    def __init__(self, workers: int | None, items: int) -> None:
        n = (os.cpu_count() or 1) if workers is None else check_int("workers", workers, 1)
        if n > MAX_WORKERS:
            raise ParameterError("workers", workers, f"must be at most {MAX_WORKERS}")
        self.items = items
        self.count = min(n, items)
        self._pool = ThreadPoolExecutor(self.count) if self.count > 1 else None

    def map(self, work: Callable[[int], T]) -> list[T]:
        """work(i) for every index, on the threads."""
        if self._pool is None:
            return [work(i) for i in range(self.items)]
        out: list[Any] = [None] * self.items

        def run(first: int) -> None:
            for i in range(first, self.items, self.count):
                out[i] = work(i)

        list(self._pool.map(run, range(self.count)))
        return out

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


class Batch:
    """Independent simulations of ``scenes`` in one engine, stepped together."""

    def __init__(
        self,
        scenes: Sequence[Scene],
        engine: str = engines.DEFAULT_ENGINE,
        options: engines.EngineOptions | Mapping[str, Any] | None = None,
        workers: int | None = None,
    ) -> None:
        scenes = list(scenes)
        if not scenes or not all(isinstance(s, Scene) for s in scenes):
            raise ParameterError("scenes", f"{len(scenes)} items", "must be one or more Scenes")
        self._workers = Workers(workers, len(scenes))
        self.workers = self._workers.count
        self.sims: list[Simulation] = [engines.build(s, engine, options) for s in scenes]

    def __len__(self) -> int:
        return len(self.sims)

    def step(self, n: int = 1) -> None:
        """Advance every simulation by n steps (each its own scene's dt)."""
        n = check_int("n", n, 0)
        self._workers.map(lambda i: self.sims[i].step(n))

    def states(self) -> list[State]:
        return [sim.state() for sim in self.sims]

    def close(self) -> None:
        self._workers.close()

    def __enter__(self) -> Batch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
