"""The tasks: what the scene is, how an episode starts, what is rewarded and measured.

Each task is a dataclass of its own settings (the keyword arguments of ``gymnasium.make``
beyond EnvConfig's). ``configure`` fixes the topology and the base scene once; ``scene`` draws
each reset's material; ``start`` places the tool; ``evaluate`` returns the reward and the info
(``is_success`` and ``metric`` always). Everything here reads the simulation through the
engine protocol only.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from springmesh.engines import RuntimeEdits
from springmesh.envs import metrics
from springmesh.envs.config import EnvConfig
from springmesh.envs.tools import Hand, Probe
from springmesh.errors import (
    ParameterError,
    UnsupportedSceneError,
    check_positive,
    check_vector,
)
from springmesh.gripper import corner_node, preset
from springmesh.gripper.script import grasp_options
from springmesh.material import Material
from springmesh.rotations import rotation
from springmesh.scene import Ground, Scene
from springmesh.topology import Topology, grid, multilayer

if TYPE_CHECKING:
    from springmesh.envs.env import SpringmeshEnv

# The grasp demo's cloth (gripper.cloth_scene): stable at dt = 0.01 s, dt*sqrt(k/m) = 0.71.
CLOTH = dict(k=50.0, c=1.0, joint="configurable", node_mass=0.01, friction=0.6,
             node_gravity=True, fixed="none")  # fmt: skip
RADIUS_PER_SPACING = 0.2  # node sphere radius / spacing (0.01 m on the demo's 0.05 m)
CRUMPLE_SPEED = 1.0  # [m/s] of the node that ClothFlatten's reset carries
CRUMPLE_SETTLE = 100  # physics steps the dropped cloth falls and settles
CRUMPLE_TRIES = 5
# Fold and Flatten's cloth: the demo cloth's bending (k r^2 = 5e-3 N m/rad) springs a fold or
# a crumple back open within a second; at 1e-4 N m/rad they stay.
LIMP = {"angular_stiffness": 1e-4}
SUCCESS_BONUS = 5.0  # added on the step that succeeds
LIFT_REWARD_MAX = 3.0  # CornerLift's largest reward a step


def _material(base: Material, given: Any, preset_material) -> Material:
    if isinstance(given, Material):
        return given
    if isinstance(given, str):
        return preset_material(given)
    if isinstance(given, Mapping):
        return base.replace(**given)
    return base


class Task:
    """What every task provides (see the module's docstring)."""

    tool = "hand"
    horizon = 100
    ends_on_success = True
    failure_reward = -10.0
    goal_size = 0
    color_range: tuple[float, float] | None = None

    def configure(self, cfg: EnvConfig) -> None:
        raise NotImplementedError

    def engine_options(self, cfg: EnvConfig) -> dict[str, Any]:
        """The engine's grasp options (what it needs to hold a cloth by friction) under the
        user's."""
        return grasp_options(cfg.engine, dict(cfg.engine_options or {}))

    def scene(self, rng: np.random.Generator) -> Scene:
        """This episode's scene: the base one with the randomised material fields drawn."""
        ranges = self.cfg.randomize or {}
        if not ranges:
            return self.base_scene
        drawn = {name: float(rng.uniform(lo, hi)) for name, (lo, hi) in ranges.items()}
        try:
            material = self.base_scene.material.replace(**drawn)
        except ParameterError as e:
            raise ParameterError("randomize", drawn, f"drew an invalid material: {e}") from None
        return dataclasses.replace(self.base_scene, material=material)

    def start(self, env: SpringmeshEnv, rng: np.random.Generator) -> Hand | Probe:
        raise NotImplementedError

    def evaluate(self, env: SpringmeshEnv) -> tuple[float, dict[str, Any]]:
        raise NotImplementedError

    def goal(self, env: SpringmeshEnv) -> np.ndarray:
        return np.zeros(0)

    def view_points(self) -> np.ndarray:
        raise NotImplementedError


class ClothTask(Task):
    """A free cloth lying on the ground and the parallel-jaw hand above it."""

    material_defaults: dict[str, Any] = {}  # the task's changes to the demo cloth

    def configure(self, cfg: EnvConfig) -> None:
        self.cfg = cfg
        cells = cfg.cells or (10, 10)
        size = cfg.size or (0.5, 0.5)
        self.topology: Topology = grid(cells, size)
        spacing = self.topology.spacing
        r = RADIUS_PER_SPACING * spacing
        base = Material(**{**CLOTH, **self.material_defaults}, collider_radius=r)

        def calibrated(name: str) -> Material:
            from springmesh.presets import free_cloth

            return Material().replace(**free_cloth(name, spacing, r))

        material = _material(base, cfg.material, calibrated)
        if cfg.friction is not None:
            material = material.replace(friction=cfg.friction)
        self.radius = material.radius(self.topology)
        ground = Ground(height=-self.radius, friction=material.friction)
        self.base_scene = Scene(self.topology, material, ground=ground)
        self.spec = preset(cfg.gripper)
        # The closed grip: narrower than a node so that the pads squeeze it; with a grip force
        # (refused here, before anything is built) the fingers close all the way and the
        # force stops them.
        if cfg.grip_force is None:
            self.grip = max(self.spec.stroke_min, 2 * self.radius * (1 - cfg.squeeze))
        else:
            self.spec.check_force(cfg.grip_force)
            self.grip = self.spec.stroke_min
        if self.grip >= self.spec.stroke_max:
            raise ParameterError(
                "squeeze", cfg.squeeze,
                f"leaves a grip of {self.grip:.3g} m, wider than {cfg.gripper}'s stroke",
            )  # fmt: skip
        p = self.topology.positions
        self.centre = p.mean(axis=0)
        reach = 0.3 * float(np.ptp(p[:, :2], axis=0).max()) + 0.1
        lo = np.r_[p[:, :2].min(axis=0) - reach, -self.radius]
        hi = np.r_[p[:, :2].max(axis=0) + reach, 0.5]
        self.bounds = (lo, hi)
        self.color_range = (-self.radius, 0.15)

    def hand(self, env: SpringmeshEnv, position: np.ndarray, yaw: float) -> Hand:
        cfg = self.cfg
        return Hand(env.sim, self.spec, position, yaw, self.grip, cfg.hand_speed,
                    cfg.yaw_speed, self.bounds, cfg.grip_force)  # fmt: skip

    def view_points(self) -> np.ndarray:
        p = self.topology.positions
        return np.vstack([p, p + [0.0, 0.0, 0.15]])


def diagonal_yaw(node: np.ndarray, centre: np.ndarray) -> float:
    """The hand's yaw that closes the pads along the line from ``node`` to ``centre``."""
    d = centre[:2] - node[:2]
    return math.atan2(d[1], d[0])


@dataclasses.dataclass
class CornerLift(ClothTask):
    """Grasp the cloth's +x+y corner and lift it by ``lift`` [m]; success: the corner within
    1 cm of the target height, held with slip under 2 mm, for 0.5 s."""

    lift: float = 0.10
    tolerance: float = 0.01  # [m]
    max_slip: float = 0.002  # [m]
    hold_time: float = 0.5  # [s]
    goal_size = 7  # corner position (3), velocity (3), target height (1)

    def __post_init__(self) -> None:
        for name in ("lift", "tolerance", "max_slip", "hold_time"):
            check_positive(name, getattr(self, name))

    def start(self, env: SpringmeshEnv, rng: np.random.Generator) -> Hand:
        self.corner = corner_node(env.scene)
        p = env.sim.state().node_positions[self.corner]
        self.target = float(p[2] + self.lift)
        self.ref: np.ndarray | None = None
        self.streak = 0.0
        self.slip = 0.0
        offset = np.r_[rng.uniform(-0.03, 0.03, 2), rng.uniform(0.06, 0.10)]
        yaw = diagonal_yaw(p, self.centre) + rng.uniform(-0.5, 0.5)
        return self.hand(env, p + offset, yaw)

    def evaluate(self, env: SpringmeshEnv) -> tuple[float, dict[str, Any]]:
        hand: Hand = env.tool  # type: ignore[assignment]
        p = env.sim.state().node_positions[self.corner]
        forces, touched = hand.pad_forces()
        held = all(self.corner in t for t in touched)
        if held:
            g = hand.gripper
            rel = rotation(g.quaternion).inv().apply(p - g.position)
            if self.ref is None:
                self.ref = rel
            self.slip = float(np.linalg.norm(rel - self.ref))
        else:
            self.ref, self.slip = None, 0.0
        error = abs(float(p[2]) - self.target)
        ok = held and error < self.tolerance and self.slip < self.max_slip
        self.streak = self.streak + env.dt_env if ok else 0.0
        success = self.streak >= self.hold_time - 1e-9
        reach = float(np.linalg.norm(hand.gripper.position - p))
        # Staged as ManiSkill's dense rewards are: reach (0..1), then, held, lift (1..2).
        reward = 1.0 - math.tanh(10.0 * reach)
        if held:
            reward += 2.0 - math.tanh(3.0 * error / self.lift)
        if success:  # the episode ends: what holding at the target to the horizon would earn
            reward += LIFT_REWARD_MAX * max(env.horizon - env.steps, 0) + SUCCESS_BONUS
        info = {"is_success": success, "metric": error, "held": held, "slip": self.slip,
                "grip_force": float(forces.min()) if len(forces) else 0.0}  # fmt: skip
        return reward, info

    def goal(self, env: SpringmeshEnv) -> np.ndarray:
        s = env.sim.state()
        c = self.corner
        return np.r_[s.node_positions[c], s.node_velocities[c], self.target]


@dataclasses.dataclass
class Fold(ClothTask):
    """Fold the cloth in half along its centre line x = centre: the +x half onto the -x half.
    The metric is SoftGym's (metrics.fold_distance; lower is better); success: under
    ``success_distance`` [m] (None: two node radii, the layers' own gap, plus a tenth of the
    half width)."""

    success_distance: float | None = None
    ends_on_success = False
    horizon = 300
    material_defaults = LIMP

    def __post_init__(self) -> None:
        if self.success_distance is not None:
            check_positive("success_distance", self.success_distance)

    def configure(self, cfg: EnvConfig) -> None:
        super().configure(cfg)
        p = self.topology.positions
        self.pairs = metrics.mirror_pairs(p, float(self.centre[0]))
        self.half_width = float(np.ptp(p[:, 0])) / 2
        self.threshold = self.success_distance or 2 * self.radius + 0.1 * self.half_width

    def start(self, env: SpringmeshEnv, rng: np.random.Generator) -> Hand:
        self.start_positions = env.sim.state().node_positions.copy()
        offset = np.r_[rng.uniform(-0.05, 0.05, 2), rng.uniform(0.08, 0.12)]
        return self.hand(env, self.centre + offset, rng.uniform(-math.pi, math.pi))

    def evaluate(self, env: SpringmeshEnv) -> tuple[float, dict[str, Any]]:
        p = env.sim.state().node_positions
        pair, drift, total = metrics.fold_distance(p, self.start_positions, self.pairs)
        info = {"is_success": total < self.threshold, "metric": total, "pair_distance": pair,
                "drift": drift}  # fmt: skip
        return -total / self.half_width, info


@dataclasses.dataclass
class Flatten(ClothTask):
    """Spread a crumpled cloth flat. Each reset takes a seeded random node up to a random height
    in ``drop_height`` [m], carries it across the cloth (0.4 to 0.8 of its width, a random
    direction), lays it down and lets go; the metric is SoftGym's normalised coverage
    (0 as dropped, 1 flat); success: coverage of ``success_coverage`` of the flat cloth's.
    A drop that covers more than ``max_start_coverage`` of it is drawn again (5 tries)."""

    drop_height: tuple[float, float] = (0.2, 0.4)
    success_coverage: float = 0.9
    max_start_coverage: float = 0.8  # a drop covering more is drawn again
    material_defaults = LIMP
    ends_on_success = False
    horizon = 200

    def __post_init__(self) -> None:
        lo, hi = check_vector("drop_height", self.drop_height, 2, "must be (low, high) [m]")
        if not 0 < lo <= hi:
            raise ParameterError("drop_height", self.drop_height, "must be 0 < low <= high")
        self.drop_height = (lo, hi)
        for name in ("success_coverage", "max_start_coverage"):
            s = check_positive(name, getattr(self, name))
            if s > 1:
                raise ParameterError(name, s, "must be a fraction in (0, 1]")

    def configure(self, cfg: EnvConfig) -> None:
        super().configure(cfg)
        p = self.topology.positions
        half = float(np.ptp(p[:, :2], axis=0).max())  # the raster spans twice the cloth
        self.raster = metrics.Raster(self.centre, half, self.topology.spacing)
        self.flat_area = self.raster.area(p)

    def start(self, env: SpringmeshEnv, rng: np.random.Generator) -> Hand:
        sim = env.sim
        if not isinstance(sim, RuntimeEdits):
            raise UnsupportedSceneError(
                f"ClothFlatten crumples its cloth with runtime edits, which engine "
                f"{sim.engine!r} does not provide"
            )
        # A drop that leaves the cloth nearly flat is drawn again (from a fresh simulation,
        # so the seed alone decides), up to CRUMPLE_TRIES times.
        for attempt in range(CRUMPLE_TRIES):
            if attempt:
                sim = env.fresh_simulation()
            self._crumple(sim, env.scene.dt, rng)
            covered = self.raster.area(sim.state().node_positions) / self.flat_area
            if covered <= self.max_start_coverage:
                break
        self.start_area = self.raster.area(sim.state().node_positions)
        offset = np.r_[rng.uniform(-0.05, 0.05, 2), rng.uniform(0.15, 0.2)]
        return self.hand(env, self.centre + offset, rng.uniform(-math.pi, math.pi))

    def _crumple(self, sim: Any, dt: float, rng: np.random.Generator) -> None:
        top = np.flatnonzero(self.topology.layer == 0)
        node = int(rng.choice(top))
        height = float(rng.uniform(*self.drop_height))
        turn = rng.uniform(-math.pi, math.pi)
        shift = float(rng.uniform(0.4, 0.8)) * float(np.ptp(self.topology.positions[:, 0]))
        # Raise the node, carry it across and lay it down over the rest, let go: a random
        # fold over itself, then the drop's own crumples.
        p0 = sim.state().node_positions[node].copy()
        p1 = p0 + [0.0, 0.0, height]
        p2 = p0 + [shift * math.cos(turn), shift * math.sin(turn), 0.05 - p0[2]]
        sim.set_node_pinned(node, True)
        for a, b in ((p0, p1), (p1, p2)):
            n = max(1, math.ceil(float(np.linalg.norm(b - a)) / (CRUMPLE_SPEED * dt)))
            for i in range(1, n + 1):
                sim.move_pinned_node(node, a + (b - a) * (i / n))
                sim.step(1)
        sim.set_node_pinned(node, False)
        sim.step(CRUMPLE_SETTLE)

    def evaluate(self, env: SpringmeshEnv) -> tuple[float, dict[str, Any]]:
        area = self.raster.area(env.sim.state().node_positions)
        coverage = metrics.normalised_coverage(area, self.start_area, self.flat_area)
        covered = area / self.flat_area
        info = {"is_success": covered >= self.success_coverage, "metric": coverage,
                "covered_fraction": covered}  # fmt: skip
        return coverage, info


@dataclasses.dataclass
class PadPress(Task):
    """Press a multilayer foam pad (the ``foam-pad`` set-up: 10 x 10 x 5 cm, E = 50 kPa, its
    bottom layer held) with a 2 cm probe to ``target_force`` [N] and hold it; success: within
    ``tolerance`` (a fraction) of it for ``hold_time`` [s]."""

    target_force: float = 1.0
    tolerance: float = 0.1
    hold_time: float = 0.5
    probe_speed: float = 0.01  # [m/s] at |action| = 1 (0.5 mm an env step)
    probe_size: float = 0.02  # edge [m]
    tool = "probe"
    goal_size = 1
    failure_reward = -10.0

    def __post_init__(self) -> None:
        for name in ("target_force", "tolerance", "hold_time", "probe_speed", "probe_size"):
            check_positive(name, getattr(self, name))

    def configure(self, cfg: EnvConfig) -> None:
        from springmesh import presets

        self.cfg = cfg
        setup = presets.setup("foam-pad")
        params = {**setup.topology, "cells": cfg.cells or setup.topology["cells"],
                  "size": cfg.size or setup.topology["size"]}  # fmt: skip
        self.topology = multilayer(**params)

        def calibrated(name: str) -> Material:
            if name != "foam":
                raise ParameterError("material", name, "PadPress takes the 'foam' preset only")
            return Material().replace(**setup.material)

        material = _material(Material().replace(**setup.material), cfg.material, calibrated)
        if cfg.friction is not None:
            material = material.replace(friction=cfg.friction)
        self.base_scene = Scene(self.topology, material)
        p = self.topology.positions
        self.surface = float(p[:, 2].max()) + material.radius(self.topology)
        self.centre = p.mean(axis=0)
        self.thickness = float(np.ptp(p[:, 2]))
        self.color_range = (float(p[:, 2].min()), float(p[:, 2].max()))

    def engine_options(self, cfg: EnvConfig) -> dict[str, Any]:
        return dict(cfg.engine_options or {})

    def start(self, env: SpringmeshEnv, rng: np.random.Generator) -> Probe:
        half = self.probe_size / 2
        gap = float(rng.uniform(0.002, 0.01))
        at = np.r_[self.centre[:2] + rng.uniform(-0.01, 0.01, 2), self.surface + half + gap]
        bounds = (self.surface + half - self.thickness / 2, self.surface + half + 0.05)
        self.streak = 0.0
        return Probe(env.sim, np.full(3, half), at, self.probe_speed, bounds,
                     env.scene.material.friction)  # fmt: skip

    def evaluate(self, env: SpringmeshEnv) -> tuple[float, dict[str, Any]]:
        probe: Probe = env.tool  # type: ignore[assignment]
        force = probe.force()
        error = abs(force - self.target_force) / self.target_force
        self.streak = self.streak + env.dt_env if error < self.tolerance else 0.0
        success = self.streak >= self.hold_time - 1e-9
        reward = -min(error, 2.0) + (SUCCESS_BONUS if success else 0.0)
        depth = self.surface - (probe.position[2] - probe.half_size[2])
        info = {"is_success": success, "metric": error, "force": force, "depth": float(depth)}
        return reward, info

    def goal(self, env: SpringmeshEnv) -> np.ndarray:
        return np.array([self.target_force])

    def view_points(self) -> np.ndarray:
        p = self.topology.positions
        return np.vstack([p, p + [0.0, 0.0, 0.06]])


TASKS: dict[str, type[Task]] = {
    "ClothCornerLift": CornerLift,
    "ClothFold": Fold,
    "ClothFlatten": Flatten,
    "PadPress": PadPress,
}
