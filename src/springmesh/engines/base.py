"""What every engine adapter provides, and engine-independent run control.

An adapter turns a :class:`~springmesh.scene.Scene` into a running simulation whose state
comes out as numpy arrays in topology order. Everything here works on any adapter.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from springmesh import measure
from springmesh.errors import SimulationError, check_positive
from springmesh.scene import Scene


@runtime_checkable
class Simulation(Protocol):
    """A running simulation of one scene."""

    scene: Scene
    engine: str

    @property
    def time(self) -> float:
        """Simulated time [s]."""

    def step(self, n: int = 1) -> None:
        """Advance n fixed steps of scene.dt."""

    def node_positions(self) -> np.ndarray:
        """(N, 3) node centres [m], topology order."""

    def node_velocities(self) -> np.ndarray:
        """(N, 3) node linear velocities [m/s]."""

    def object_poses(self) -> np.ndarray:
        """(K, 7) object poses: position (3) then quaternion (w, x, y, z)."""

    def object_velocities(self) -> np.ndarray:
        """(K, 3) object linear velocities [m/s]."""

    def contact_forces(self) -> np.ndarray:
        """(K, 3) net contact force on each object over the last step [N]."""

    def set_node_forces(self, forces: np.ndarray | None) -> None:
        """External forces (N, 3) [N] on the nodes at every step until changed; None: none."""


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
        if int(self.check_every) < 1:
            raise ValueError("check_every must be >= 1")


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
    """Largest free-node or object speed the engine reports; raises SimulationError on NaN
    or on a speed above ``explode_speed``."""
    fixed = sim.scene.fixed
    pos = sim.node_positions()
    vel = np.concatenate([sim.node_velocities()[~fixed], sim.object_velocities()])
    speed = measure.max_speed(vel)
    if not (np.isfinite(pos).all() and math.isfinite(speed)) or speed > explode_speed:
        raise SimulationError(
            f"the simulation blew up at t={sim.time:.3f} s (max speed {speed:.3g} m/s): "
            + stability_hint(sim.scene)
        )
    return speed


def _points(sim: Simulation) -> np.ndarray:
    """Free-node and object centres: what must stop moving for the scene to be at rest."""
    return np.concatenate([sim.node_positions()[~sim.scene.fixed], sim.object_poses()[:, :3]])


def stability_hint(scene: Scene) -> str:
    """Name the likely cause of numerical trouble: the step against the fastest spring."""
    k, _ = scene.material.link_coefficients(scene.topology)
    omega_dt = scene.dt * math.sqrt(
        float(k.max(initial=scene.material.k)) / scene.material.node_mass
    )
    return (
        f"dt*sqrt(k_max/m) = {omega_dt:.2f} (dt={scene.dt} s, k_max={k.max():.3g} N/m, "
        f"m={scene.material.node_mass} kg); above ~1 the step is too large for k/m: "
        "lower dt or k, raise node_mass, or use the accurate profile"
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
    # TGS reports a residual velocity (about g*dt/2) for a body resting on springs.
    before, t_before = _points(sim), sim.time
    speed = float("inf")
    settled, reason = False, ""
    while True:
        if sim.time - start_time >= c.max_time - 1e-9:
            reason = f"not settled after {c.max_time:g} s (max speed {speed:.3g} m/s)"
            break
        sim.step(c.check_every)
        check_state(sim, c.explode_speed)
        now = _points(sim)
        speed = measure.max_speed((now - before) / (sim.time - t_before))
        before, t_before = now, sim.time
        why = stop(sim) if stop is not None else None
        if why:
            reason = why
            break
        if speed < c.speed:
            calm_since = sim.time if calm_since is None else calm_since
            if sim.time - calm_since >= c.hold - 1e-9:
                settled, reason = True, "settled"
                break
        else:
            calm_since = None
    wall = time.perf_counter() - t0
    steps = round((sim.time - start_time) / sim.scene.dt)
    return RunResult(settled, sim.time - start_time, steps, wall, speed, reason)
