"""One scenario, run to rest and measured: the paper's protocol for a single case.

Engine-independent: it drives any Simulation and reads measurements from state arrays.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from springmesh import engines, measure
from springmesh.engines import EngineOptions
from springmesh.engines.protocol import diagnostics_of
from springmesh.rest import RestCriterion, run_until_rest
from springmesh.scene import Scene


@dataclasses.dataclass(frozen=True)
class Result:
    """What a settled (or not) scenario measured. Lengths in m, forces in N."""

    d_mean: float  # mean downward deflection of the free nodes
    k_eq: float  # m g / D_mean over the total load mass (inf without load)
    settled: bool
    reason: str  # "settled" or why not
    sim_time: float
    steps: int
    wall_time: float  # stepping only [s]
    build_time: float  # building the engine scene [s]
    steps_per_second: float
    max_deflection: float  # largest downward node displacement
    load_height: float | None  # resting z of the first object's centre
    contact_force: float | None  # upward contact force on the objects at the end
    load_mass: float
    engine: str
    engine_options: dict[str, Any]
    # The engine's own account of the run, where it keeps one (msd: iterations, steps that did
    # not converge, the deepest penetration); None for engines that keep none.
    diagnostics: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in dataclasses.asdict(self).items()
        }


def load_lost(sim: engines.Simulation) -> bool:
    """True when an object fell through the mesh (below its lowest node by a clear margin)."""
    s = sim.state()
    r = sim.scene.material.radius(sim.scene.topology)
    z_low = s.node_positions[:, 2].min()
    return any(
        pose[2] < z_low - 2 * r - 2 * o.half_height
        for pose, o in zip(s.object_poses, sim.objects, strict=True)
    )


def _lost_reason(sim: engines.Simulation) -> str | None:
    return f"the load fell through the mesh at t={sim.time:.2f} s" if load_lost(sim) else None


class _Observed:
    """A simulation stepped one step at a time, ``on_step`` called after each (a recorder
    taking frames at its own rate); everything else is the simulation's. One step at a time
    is the same physics as n at once on every engine."""

    def __init__(self, sim: engines.Simulation, on_step: Callable[[Any], None]) -> None:
        self._sim, self._on_step = sim, on_step

    def step(self, n: int = 1) -> None:
        for _ in range(int(n)):
            self._sim.step(1)
            self._on_step(self._sim)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sim, name)


def run_scene(
    scene: Scene,
    engine: str = engines.DEFAULT_ENGINE,
    options: EngineOptions | dict[str, Any] | None = None,
    criterion: RestCriterion | None = None,
    on_step: Callable[[engines.Simulation], None] | None = None,
) -> tuple[Result, engines.Simulation]:
    """Build ``scene`` in ``engine`` with its ``options``, run it to rest, and measure.
    ``on_step``: called with the simulation once built and after every step."""
    c = criterion or RestCriterion()
    t0 = time.perf_counter()
    sim = engines.build(scene, engine, options)
    build_time = time.perf_counter() - t0

    if on_step is not None:
        on_step(sim)
        run = run_until_rest(_Observed(sim, on_step), c, stop=_lost_reason)  # type: ignore[arg-type]
    else:
        run = run_until_rest(sim, c, stop=_lost_reason)
    said = diagnostics_of(sim)
    diagnostics = said.to_dict() if said is not None else None
    reason = run.reason
    # A result the solver cannot fully vouch for says so where the reason is read.
    if diagnostics and diagnostics.get("unconverged_steps"):
        reason += f" ({diagnostics['unconverged_steps']} steps above the solver's tolerance)"
    for warning in (diagnostics or {}).get("warnings", ()):
        reason += f" ({warning})"
    top = scene.topology
    state = sim.state()
    pos = state.node_positions
    dm = measure.d_mean(top.positions, pos, scene.fixed)
    mass = float(sum(o.mass for o in scene.objects))
    forces = sim.contact_forces()
    result = Result(
        d_mean=dm,
        k_eq=measure.k_eq(mass, dm, scene.gravity) if mass else float("inf"),
        settled=run.settled,
        reason=reason,
        sim_time=run.sim_time,
        steps=run.steps,
        wall_time=run.wall_time,
        build_time=build_time,
        steps_per_second=run.steps_per_second,
        max_deflection=float(measure.node_deformation(top.positions, pos).max(initial=0.0)),
        load_height=float(state.object_poses[0, 2]) if scene.objects else None,
        contact_force=float(np.sum(forces[:, 2])) if scene.objects else None,
        load_mass=mass,
        engine=sim.engine,
        engine_options=sim.options.to_dict(),
        diagnostics=diagnostics,
    )
    return result, sim
