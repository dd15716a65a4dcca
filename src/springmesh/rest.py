"""Run control above the engines: rest detection and the NaN/explosion guard.

Works on any :class:`~springmesh.engines.Simulation`, through its state snapshots only.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np

from springmesh import measure
from springmesh.engines.protocol import Simulation, State, diagnostics_of
from springmesh.errors import SimulationError, check_int, check_positive, check_real
from springmesh.scene import Scene


@dataclasses.dataclass(frozen=True)
class RestCriterion:
    """Settled: the largest node and object speed stays below ``speed`` for ``hold`` seconds."""

    speed: float = 1e-3  # [m/s]
    hold: float = 0.5  # [s]
    max_time: float = 60.0  # give up after this much simulated time [s]
    check_every: int = 5  # steps between checks
    explode_speed: float = 1e3  # a speed above this is numerical trouble [m/s]

    def __post_init__(self) -> None:
        check_positive("speed", self.speed)
        check_positive("hold", self.hold, allow_zero=True)
        check_positive("max_time", self.max_time)
        check_positive("explode_speed", self.explode_speed)
        object.__setattr__(self, "check_every", check_int("check_every", self.check_every, 1))
        for name in ("speed", "hold", "max_time", "explode_speed"):
            object.__setattr__(self, name, check_real(name, getattr(self, name)))


@dataclasses.dataclass(frozen=True)
class RunResult:
    settled: bool
    sim_time: float
    steps: int
    wall_time: float
    max_speed: float  # at the end [m/s]
    reason: str  # "settled", or why not

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.wall_time if self.wall_time > 0 else float("inf")


def check_state(sim: Simulation, explode_speed: float = 1e3) -> float:
    """Largest free-node or object speed of ``sim``; raises SimulationError on NaN or on a
    speed above ``explode_speed``."""
    s = sim.state()
    speed = float(  # np.max keeps a NaN (Python's max may drop it)
        np.max([
            measure.max_speed(s.node_velocities, s.node_pinned),
            measure.max_speed(s.object_velocities[:, :3]),
        ])
    )  # fmt: skip
    if not (np.isfinite(s.node_positions).all() and math.isfinite(speed)) or (
        speed > explode_speed
    ):
        d = diagnostics_of(sim)
        said = d.warnings if d is not None else ()
        raise SimulationError(
            f"the simulation blew up at t={s.time:.3f} s (max speed {speed:.3g} m/s): "
            + stability_hint(sim.scene)
            + "".join(f"; the engine warned: {w}" for w in said)
        )
    return speed


def _points(s: State) -> np.ndarray:
    """Free-node and object centres: what must stop moving for the scene to be at rest."""
    return np.concatenate([s.node_positions[~s.node_pinned], s.object_poses[:, :3]])


def stability_hint(scene: Scene) -> str:
    """Name the likely cause of numerical trouble: the step against the fastest spring, and
    against the strongest damper where that one is beyond the step too."""
    k_max, omega_dt = scene.stiffest_link()
    m = scene.material.node_mass
    _, c = scene.material.link_coefficients(scene.topology)
    c_max = float(c.max(initial=scene.material.c))
    damp_dt = scene.dt * c_max / m
    hint = (
        f"dt*sqrt(k_max/m) = {omega_dt:.3g} (dt={scene.dt:g} s, k_max={k_max:.3g} N/m, m={m:g} kg)"
    )
    if damp_dt > 1e3:  # far past what a step's implicit damping still resolves
        hint += f" and dt*c_max/m = {damp_dt:.3g} (c_max={c_max:.3g} N s/m)"
    return hint + (
        "; above ~1 the step is too large for k/m: lower dt or k, raise node_mass, or use a "
        "more accurate engine or profile"
    )


def run_until_rest(
    sim: Simulation,
    criterion: RestCriterion | None = None,
    stop: Callable[[Simulation], str | None] | None = None,
) -> RunResult:
    """Step until settled, until criterion.max_time, or until ``stop`` names a reason."""
    c = criterion or RestCriterion()
    t0 = time.perf_counter()
    start_time = sim.time
    calm_since: float | None = None
    check_state(sim, c.explode_speed)
    # Rest is judged on how far things move between checks, not on reported velocities:
    # PhysX's TGS reports a residual velocity (about g*dt/2) for a body resting on springs.
    s = sim.state()
    before, t_before = _points(s), s.time
    speed = float("inf")
    settled, reason = False, ""
    while True:
        if sim.time - start_time >= c.max_time - 1e-9:
            reason = f"not settled after {c.max_time:g} s (max speed {speed:.3g} m/s)"
            break
        sim.step(c.check_every)
        check_state(sim, c.explode_speed)
        s = sim.state()
        now = _points(s)
        speed = measure.max_speed((now - before) / (s.time - t_before))
        before, t_before = now, s.time
        why = stop(sim) if stop is not None else None
        if why:
            reason = why
            break
        if speed < c.speed:
            calm_since = s.time if calm_since is None else calm_since
            if s.time - calm_since >= c.hold - 1e-9:
                settled, reason = True, "settled"
                break
        else:
            calm_since = None
    wall = time.perf_counter() - t0
    steps = round((sim.time - start_time) / sim.scene.dt)
    return RunResult(settled, sim.time - start_time, steps, wall, speed, reason)
