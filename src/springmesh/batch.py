"""Many independent simulations stepped together: environments for learning, parameter
studies on one machine. Engine-agnostic: a batch is a list of Simulations built as usual.

Each step call advances every simulation by n steps, on ``workers`` threads. Threads help as
far as an engine releases Python's GIL while it steps: msd makes its n steps in one compiled
call that does; ``springmesh bench --workload batch`` measures what 1 and 2 cores give
(docs/benchmarks.md). Each simulation's answer is its own, whatever the number of workers.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from springmesh import engines
from springmesh.engines.protocol import Simulation, State
from springmesh.errors import ParameterError, check_int
from springmesh.scene import Scene

MAX_WORKERS = 64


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
        n = (os.cpu_count() or 1) if workers is None else check_int("workers", workers, 1)
        if n > MAX_WORKERS:
            raise ParameterError("workers", workers, f"must be at most {MAX_WORKERS}")
        self.workers = min(n, len(scenes))
        self.sims: list[Simulation] = [engines.build(s, engine, options) for s in scenes]
        self._pool = ThreadPoolExecutor(self.workers) if self.workers > 1 else None

    def __len__(self) -> int:
        return len(self.sims)

    def step(self, n: int = 1) -> None:
        """Advance every simulation by n steps (each its own scene's dt)."""
        n = check_int("n", n, 0)
        if self._pool is None:
            for sim in self.sims:
                sim.step(n)
            return
        # One task per worker, each stepping a contiguous share: fewer hand-offs than one
        # task per simulation.
        shares = [self.sims[i :: self.workers] for i in range(self.workers)]
        list(self._pool.map(lambda share: [sim.step(n) for sim in share], shares))

    def states(self) -> list[State]:
        return [sim.state() for sim in self.sims]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def __enter__(self) -> Batch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
