"""A parallel-jaw gripper and the original demo's scripted grasp. Engine-free.

The gripper is two finger pads on a prismatic axis, driven by stroke (opening) and speed
like the originals' grippers; the hand moves kinematically in 6 DoF. This module holds the
presets, the kinematics (pad poses from hand pose and opening) and the scripted sequence. An
engine realises the pads as kinematic boxes (see :class:`PadEngine`); the cloth is held by
contact and friction only, never attached.

Hand frame: the pads close along the hand's x axis, the fingers point along its -z axis
(identity orientation: a gripper pointing straight down), and the hand position is the tool
centre point (TCP) midway between the pads' centres.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from springmesh.errors import ParameterError, check_choice, check_positive
from springmesh.material import Material
from springmesh.scene import Ground, Scene
from springmesh.topology import grid


@dataclasses.dataclass(frozen=True)
class GripperSpec:
    """A parallel-jaw gripper: stroke (pad opening) range [m], speed range [m/s], pads."""

    name: str
    stroke_min: float
    stroke_max: float
    speed_min: float
    speed_max: float
    pad_size: tuple[float, float, float] = (0.01, 0.02, 0.04)  # thickness, width, length [m]
    pad_friction: float = 1.0

    def __post_init__(self) -> None:
        check_positive("stroke_min", self.stroke_min, allow_zero=True)
        check_positive("stroke_max", self.stroke_max)
        check_positive("speed_min", self.speed_min)
        check_positive("speed_max", self.speed_max)
        if self.stroke_max <= self.stroke_min:
            raise ParameterError("stroke_max", self.stroke_max, f"must be > {self.stroke_min}")
        if self.speed_max < self.speed_min:
            raise ParameterError("speed_max", self.speed_max, f"must be >= {self.speed_min}")
        for v in self.pad_size:
            check_positive("pad_size", v)
        check_positive("pad_friction", self.pad_friction, allow_zero=True)

    def check_opening(self, opening: float, name: str = "opening") -> float:
        try:
            v = float(opening)
        except (TypeError, ValueError):
            raise ParameterError(name, opening, "must be a number") from None
        if not self.stroke_min - 1e-12 <= v <= self.stroke_max + 1e-12:
            raise ParameterError(
                name,
                opening,
                f"must be in {self.stroke_min}..{self.stroke_max} m ({self.name})",
            )
        return v

    def check_speed(self, speed: float) -> float:
        try:
            v = float(speed)
        except (TypeError, ValueError):
            raise ParameterError("speed", speed, "must be a number") from None
        if not self.speed_min - 1e-12 <= v <= self.speed_max + 1e-12:
            raise ParameterError(
                "speed", speed, f"must be in {self.speed_min}..{self.speed_max} m/s ({self.name})"
            )
        return v

    @property
    def pad_half_size(self) -> np.ndarray:
        return np.asarray(self.pad_size, float) / 2


# The originals' three grippers, from their data sheets (stroke = total opening).
PRESETS: dict[str, GripperSpec] = {
    "robotiq-2f85": GripperSpec("robotiq-2f85", 0.0, 0.085, 0.020, 0.150),
    "onrobot-rg2": GripperSpec("onrobot-rg2", 0.0, 0.100, 0.055, 0.180),
    "abb-smart": GripperSpec("abb-smart", 0.0, 0.050, 0.005, 0.025),
}


def preset(name: str) -> GripperSpec:
    return PRESETS[check_choice("gripper", name, tuple(PRESETS))]


# -- rotations: quaternions (w, x, y, z), as everywhere in springmesh; scipy does the algebra
def _rot(q: Sequence[float]) -> Rotation:
    return Rotation.from_quat(np.asarray(q, float), scalar_first=True)


def quat_multiply(a: Sequence[float], b: Sequence[float]) -> np.ndarray:
    """The rotation a after b."""
    return (_rot(a) * _rot(b)).as_quat(scalar_first=True)


def quat_about(axis: Sequence[float], angle: float) -> np.ndarray:
    a = np.asarray(axis, float)
    return Rotation.from_rotvec(angle * a / np.linalg.norm(a)).as_quat(scalar_first=True)


def quat_rotate(q: Sequence[float], v: np.ndarray) -> np.ndarray:
    """Rotate vectors (..., 3) by the unit quaternion q."""
    return _rot(q).apply(np.asarray(v, float))


def slerp(q0: Sequence[float], q1: Sequence[float], s: float) -> np.ndarray:
    """Spherical interpolation from q0 (s = 0) to q1 (s = 1), the short way round."""
    return Slerp([0.0, 1.0], Rotation.concatenate([_rot(q0), _rot(q1)]))(s).as_quat(
        scalar_first=True
    )


# -- the gripper's kinematics --------------------------------------------------------------
class Gripper:
    """Hand pose plus finger opening; the opening moves toward its command at ``speed``."""

    def __init__(
        self,
        spec: GripperSpec,
        position: Sequence[float] = (0.0, 0.0, 0.5),
        quaternion: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
        opening: float | None = None,
        speed: float | None = None,
    ) -> None:
        self.spec = spec
        self.position = np.zeros(3)
        self.quaternion = np.array([1.0, 0.0, 0.0, 0.0])
        self.set_pose(position, quaternion)
        self.opening = spec.check_opening(spec.stroke_max if opening is None else opening)
        self.target = self.opening
        self.speed = spec.check_speed(spec.speed_max if speed is None else speed)

    def set_pose(self, position: Sequence[float], quaternion: Sequence[float]) -> None:
        p, q = np.asarray(position, float), np.asarray(quaternion, float)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise ParameterError("hand position", position, "must be three finite numbers")
        if q.shape != (4,) or not np.isfinite(q).all() or np.linalg.norm(q) == 0:
            raise ParameterError("hand quaternion", quaternion, "must be four finite numbers")
        self.position, self.quaternion = p, q / np.linalg.norm(q)

    def command(self, opening: float, speed: float | None = None) -> None:
        """Move the fingers to ``opening`` [m] at ``speed`` [m/s] (within the spec's ranges)."""
        self.target = self.spec.check_opening(opening)
        if speed is not None:
            self.speed = self.spec.check_speed(speed)

    def update(self, dt: float) -> None:
        gap = self.target - self.opening
        self.opening += math.copysign(min(abs(gap), self.speed * dt), gap)

    @property
    def moving(self) -> bool:
        return abs(self.target - self.opening) > 1e-12

    def pad_positions(self) -> np.ndarray:
        """(2, 3) centres of the two pads in world coordinates (+x pad first)."""
        x = quat_rotate(self.quaternion, np.array([1.0, 0.0, 0.0]))
        off = (self.opening / 2 + self.spec.pad_size[0] / 2) * x
        return np.stack([self.position + off, self.position - off])

    def palm(self) -> tuple[np.ndarray, np.ndarray]:
        """Centre and half size of the palm (a visual only: it never touches anything)."""
        t, w, length = self.spec.pad_size
        half = np.array([self.spec.stroke_max / 2 + t, 1.5 * w, 0.6 * t + 0.01])
        centre = self.position + quat_rotate(self.quaternion, [0.0, 0.0, length / 2 + half[2]])
        return centre, half

    def boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centres (3, 3), quaternions (3, 4), half sizes (3, 3) of the pads and the palm."""
        palm_c, palm_h = self.palm()
        centres = np.vstack([self.pad_positions(), palm_c])
        quats = np.tile(self.quaternion, (3, 1))
        halves = np.vstack([self.spec.pad_half_size, self.spec.pad_half_size, palm_h])
        return centres, quats, halves


# -- the scripted sequence -----------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Phase:
    """One step of the script: the hand moves to a pose while the fingers go to an opening."""

    name: str
    duration: float  # [s]
    position: tuple[float, float, float]  # hand TCP at the end [m]
    quaternion: tuple[float, float, float, float]  # hand orientation at the end
    opening: float  # finger command during the phase [m]


def grasp_sequence(
    spec: GripperSpec,
    target: Sequence[float],
    toward: Sequence[float],
    grip_width: float,
    *,
    open_width: float | None = None,
    lift: float = 0.10,
    rotate: float = math.radians(45),
    approach_height: float = 0.08,
    hand_speed: float = 0.15,
    finger_speed: float | None = None,
    hold: float = 0.3,
) -> list[Phase]:
    """The original demo: open, approach, close on ``target``, lift and rotate, open, retreat.

    The pads close along the horizontal direction from ``target`` toward ``toward`` (a
    corner grasped along the cloth's diagonal keeps the pads clear of its neighbours).
    ``grip_width`` is the commanded closed opening: smaller than the grasped collider, so
    the pads squeeze it.
    """
    p = np.asarray(target, float)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise ParameterError("target", target, "must be three finite numbers")
    open_w = spec.check_opening(spec.stroke_max if open_width is None else open_width, "open_width")
    grip = spec.check_opening(grip_width, "grip_width")
    if grip >= open_w:
        raise ParameterError("grip_width", grip_width, f"must be < the open width {open_w}")
    check_positive("lift", lift)
    check_positive("approach_height", approach_height)
    check_positive("hand_speed", hand_speed)
    check_positive("hold", hold, allow_zero=True)
    v = spec.check_speed(spec.speed_max if finger_speed is None else finger_speed)
    d = np.asarray(toward, float)[:2] - p[:2]
    yaw = math.atan2(d[1], d[0]) if np.linalg.norm(d) > 0 else 0.0
    q0 = quat_about([0, 0, 1], yaw)
    q1 = quat_multiply(quat_about([0, 0, 1], rotate), q0)
    above, grasp = p + [0, 0, approach_height], p
    lifted = p + [0, 0, lift]
    retreat = lifted + [0, 0, approach_height]
    t_fingers = (open_w - grip) / v + hold
    t = lambda dist: max(dist / hand_speed, 0.1)  # noqa: E731
    tup = lambda a: tuple(map(float, a))  # noqa: E731
    return [
        Phase("open", max(open_w / v, 0.2) + hold, tup(above), tup(q0), open_w),
        Phase("approach", t(approach_height) + hold, tup(grasp), tup(q0), open_w),
        Phase("close", t_fingers, tup(grasp), tup(q0), grip),
        Phase("lift", t(lift), tup(lifted), tup(q0), grip),
        Phase("rotate", max(abs(rotate), 0.1) / 1.0 + hold, tup(lifted), tup(q1), grip),
        Phase("release", t_fingers + 0.5, tup(lifted), tup(q1), open_w),
        Phase("retreat", t(approach_height) + hold, tup(retreat), tup(q1), open_w),
    ]


def hand_pose(
    phases: Sequence[Phase], t: float, start: Phase
) -> tuple[int, np.ndarray, np.ndarray]:
    """Phase index and hand pose at time t: smooth (smoothstep) motion within each phase."""
    prev = start
    t0 = 0.0
    for i, ph in enumerate(phases):
        if t <= t0 + ph.duration or i == len(phases) - 1:
            s = min(max((t - t0) / ph.duration, 0.0), 1.0)
            s = s * s * (3 - 2 * s)
            pos = np.asarray(prev.position) + s * (np.asarray(ph.position) - prev.position)
            return i, pos, slerp(prev.quaternion, ph.quaternion, s)
        prev, t0 = ph, t0 + ph.duration
    raise AssertionError("unreachable")


# -- running it on an engine ---------------------------------------------------------------
class PadEngine(Protocol):
    """What an engine adapter provides for kinematic pads (PhysxSimulation does)."""

    scene: Scene

    @property
    def time(self) -> float: ...

    def step(self, n: int = 1) -> None: ...

    def node_positions(self) -> np.ndarray: ...

    def add_kinematic_box(
        self, half_size: Any, position: Any, quaternion: Any = ..., friction: float = ...,
        name: str = ...,
    ) -> int: ...  # fmt: skip

    def set_kinematic_target(self, index: int, position: Any, quaternion: Any = ...) -> None: ...

    def kinematic_contact_forces(self) -> tuple[np.ndarray, list[set[int]]]: ...


def cloth_scene(
    cells: tuple[int, int] = (10, 10),
    size: tuple[float, float] = (0.5, 0.5),
    k: float = 50.0,
    c: float = 1.0,
    node_mass: float = 0.01,
    radius: float = 0.01,
    friction: float = 0.6,
    joint: str = "configurable",
) -> Scene:
    """A free cloth lying on the ground, stable at the paper's dt = 0.01 s (dt*sqrt(k/m) < 1)."""
    top = grid(cells, size)
    mat = Material(
        k=k, c=c, joint=joint, node_mass=node_mass, collider_radius=radius, friction=friction,
        node_gravity=True, fixed="none",
    )  # fmt: skip
    return Scene(top, mat, ground=Ground(height=-radius, friction=friction))


def corner_node(scene: Scene) -> int:
    """The top-layer node farthest along +x+y: the corner the demo grasps."""
    p = scene.topology.positions
    top = scene.topology.layer == 0
    score = np.where(top, p[:, 0] + p[:, 1], -np.inf)
    return int(np.argmax(score))


@dataclasses.dataclass(frozen=True)
class GraspResult:
    """What the scripted grasp measured. Lengths in m, forces in N."""

    gripper: str
    node: int  # the grasped node
    lift_commanded: float  # hand rise during "lift"
    lift_achieved: float  # the node's rise from the end of "close" to the end of "rotate"
    slip: float  # the node's motion relative to the hand over lift and rotate
    peak_contact_force: float  # largest contact force on one pad
    hold_contact_force: float  # mean pad contact force while lifted
    drop_height: float  # the node's height above its start after release and retreat
    released: bool  # the node fell back after opening (drop_height < lift / 4)
    sim_time: float
    steps: int
    wall_time: float

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class GraspRun:
    """The scripted sequence driven step by step on an engine (the viewer interleaves it
    with drawing; :meth:`run` does it all at once)."""

    def __init__(
        self,
        sim: PadEngine,
        spec: GripperSpec,
        node: int | None = None,
        lift: float = 0.10,
        squeeze: float = 0.3,
        finger_speed: float | None = None,
        **sequence_options: Any,
    ) -> None:
        self.sim, self.spec = sim, spec
        scene = sim.scene
        self.node = corner_node(scene) if node is None else int(node)
        r = scene.material.radius(scene.topology)
        check_positive("squeeze", squeeze)
        if squeeze >= 1:
            raise ParameterError("squeeze", squeeze, "must be a fraction in (0, 1)")
        self.target = target = sim.node_positions()[self.node]
        centre = scene.topology.positions.mean(axis=0)
        grip = max(spec.stroke_min, 2 * r * (1 - squeeze))
        open_w = min(spec.stroke_max, max(4 * r, grip + 0.02))
        self.phases = grasp_sequence(
            spec, target, centre, grip, open_width=sequence_options.pop("open_width", open_w),
            lift=lift, finger_speed=finger_speed, **sequence_options,
        )  # fmt: skip
        self.lift = float(lift)
        first = self.phases[0]
        self.start = dataclasses.replace(first, name="start", duration=0.0)
        self.gripper = Gripper(spec, first.position, first.quaternion, first.opening, finger_speed)
        half = spec.pad_half_size
        self.pads = [
            sim.add_kinematic_box(half, p, self.gripper.quaternion, spec.pad_friction, f"pad_{i}")
            for i, p in enumerate(self.gripper.pad_positions())
        ]
        self.duration = sum(ph.duration for ph in self.phases)
        self.t = 0.0
        self.phase = 0
        self.marks: dict[str, dict[str, Any]] = {}
        self.peak_force = 0.0
        self._hold_forces: list[float] = []
        self.last_forces = np.zeros(2)
        self._wall = 0.0
        self._steps = 0

    @property
    def done(self) -> bool:
        return self.t >= self.duration - 1e-9

    @property
    def phase_name(self) -> str:
        return self.phases[self.phase].name

    def _mark(self, name: str) -> None:
        p = self.sim.node_positions()[self.node]
        rel = _rot(self.gripper.quaternion).inv().apply(p - self.gripper.position)
        self.marks[name] = {"node": p, "relative": rel, "hand": self.gripper.position.copy()}

    def step(self) -> None:
        """Advance the script and the simulation by one step of scene.dt."""
        if self.done:
            return
        t0 = time.perf_counter()
        dt = self.sim.scene.dt
        self.t += dt
        i, pos, q = hand_pose(self.phases, self.t, self.start)
        if i != self.phase:  # the previous phase ended on the last step
            self._mark(self.phases[self.phase].name)
            self.phase = i
        self.gripper.command(self.phases[i].opening)
        self.gripper.set_pose(pos, q)
        self.gripper.update(dt)
        for pad, p in zip(self.pads, self.gripper.pad_positions(), strict=True):
            self.sim.set_kinematic_target(pad, p, self.gripper.quaternion)
        self.sim.step(1)
        forces, _ = self.sim.kinematic_contact_forces()
        mags = np.linalg.norm(forces[self.pads], axis=1)
        self.last_forces = mags
        self.peak_force = max(self.peak_force, float(mags.max(initial=0.0)))
        if self.phases[i].name == "rotate":
            self._hold_forces.append(float(mags.max(initial=0.0)))
        if self.done:
            self._mark(self.phases[i].name)
        self._wall += time.perf_counter() - t0
        self._steps += 1

    def run(self, on_step: Callable[[GraspRun], None] | None = None) -> GraspResult:
        while not self.done:
            self.step()
            if on_step is not None:
                on_step(self)
        return self.result()

    def result(self) -> GraspResult:
        if not self.done:
            raise ParameterError("grasp", "still running", "result() needs a finished sequence")
        m = self.marks
        lifted = float(m["rotate"]["node"][2] - m["close"]["node"][2])
        slip = float(np.linalg.norm(m["rotate"]["relative"] - m["close"]["relative"]))
        drop = float(m["retreat"]["node"][2] - self.target[2])
        hold = float(np.mean(self._hold_forces)) if self._hold_forces else 0.0
        return GraspResult(
            gripper=self.spec.name,
            node=self.node,
            lift_commanded=self.lift,
            lift_achieved=lifted,
            slip=slip,
            peak_contact_force=self.peak_force,
            hold_contact_force=hold,
            drop_height=drop,
            released=drop < self.lift / 4,
            sim_time=self._steps * self.sim.scene.dt,
            steps=self._steps,
            wall_time=self._wall,
        )
