"""Engine adapters: each turns a Scene into a Simulation (see engines.base).

Adding an engine is adding a module here and a line in ENGINES.
"""

from __future__ import annotations

from springmesh.engines.base import (
    RestCriterion,
    RunResult,
    Simulation,
    check_state,
    run_until_rest,
    stability_hint,
)
from springmesh.errors import check_choice
from springmesh.scene import Scene

ENGINES = ("physx",)


def build(scene: Scene, engine: str = "physx", **options) -> Simulation:
    """Build a simulation of ``scene`` in the named engine (imported on demand)."""
    check_choice("engine", engine, ENGINES)
    from springmesh.engines.physx import PhysxSimulation

    return PhysxSimulation(scene, **options)


__all__ = [
    "ENGINES",
    "RestCriterion",
    "RunResult",
    "Simulation",
    "build",
    "check_state",
    "run_until_rest",
    "stability_hint",
]
