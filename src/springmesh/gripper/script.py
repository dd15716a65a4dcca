"""The original demo's scripted grasp: phases, the hand's motion, and a run on an engine.

The pads are an engine's kinematic boxes (the KinematicBodies capability), or, where the
engine simulates a model whole (KinematicModels: MuJoCo), the gripper's own model on its
joints; the cloth is held by contact and friction only, never attached.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from springmesh.engines import (
    DEFAULT_ENGINE,
    EngineOptions,
    KinematicBodies,
    KinematicMeshes,
    KinematicModels,
    Simulation,
    build,
)
from springmesh.errors import ParameterError, UnsupportedSceneError, check_positive
from springmesh.gripper.kinematics import Gripper
from springmesh.gripper.scenes import cloth_scene, corner_node
from springmesh.gripper.spec import GripperSpec
from springmesh.rest import check_state
from springmesh.rotations import quat_about, quat_multiply, rotation, slerp
from springmesh.scene import Scene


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
    grip_force: float | None  # the commanded grip force (None: the pads closed to a width)
    hold_grip_force: float  # mean force the pads squeezed with while lifted (Gripper.squeeze)
    # The grip force held while lifted within 10 % of the command (None: closed to a width).
    # False: the engine's contact could not squeeze the node that hard and let it go (docs/
    # grippers.md: PhysX's PGS).
    grip_force_reached: bool | None
    drop_height: float  # the node's height above its start after release and retreat
    released: bool  # the node fell back after opening (drop_height < lift / 4)
    sim_time: float
    steps: int
    wall_time: float
    fingers: str = "pad boxes"  # what touched the cloth: also "pad meshes", "whole model"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


GRIPPING = ("close", "lift", "rotate")  # the phases a grip force holds through


class GraspRun:
    """The scripted sequence driven step by step on an engine (the viewer interleaves it
    with drawing; :meth:`run` does it all at once).

    ``whole_model``: None (the default) simulates the gripper's model whole where it has one
    and the engine can (MuJoCo), every collision geom of it touching the cloth; False keeps
    its two pads as kinematic bodies, as on every engine; True insists on the model. A pad
    is its model's box, or, where the model's finger is a mesh (the SmartGripper's), that
    mesh's convex hull on an engine with kinematic meshes (PhysX, MuJoCo) and its fitted box
    elsewhere (``fingers`` says which)."""

    def __init__(
        self,
        sim: Simulation,
        spec: GripperSpec,
        node: int | None = None,
        lift: float = 0.10,
        squeeze: float = 0.3,
        finger_speed: float | None = None,
        grip_force: float | None = None,
        to_width: bool = False,
        whole_model: bool | None = None,
        **sequence_options: Any,
    ) -> None:
        if not isinstance(sim, KinematicBodies):
            raise UnsupportedSceneError(
                f"the grasp needs kinematic bodies (gripper pads), which engine {sim.engine!r}"
                " does not provide"
            )
        self.sim, self.spec = sim, spec
        scene = sim.scene
        self.node = corner_node(scene) if node is None else int(node)
        r = scene.material.radius(scene.topology)
        check_positive("squeeze", squeeze)
        if squeeze >= 1:
            raise ParameterError("squeeze", squeeze, "must be a fraction in (0, 1)")
        self.target = target = sim.state().node_positions[self.node]
        centre = scene.topology.positions.mean(axis=0)
        grip = max(spec.stroke_min, 2 * r * (1 - squeeze))
        open_w = min(spec.stroke_max, max(4 * r, grip + 0.02))
        self.phases = grasp_sequence(
            spec, target, centre, grip, open_width=sequence_options.pop("open_width", open_w),
            lift=lift, finger_speed=finger_speed, **sequence_options,
        )  # fmt: skip
        self.lift = float(lift)
        # The fingers close until the pads squeeze with the grip force (the spec's default
        # unless told), then hold it; the planned width only times the phase, and the
        # narrowest they may go is the stroke's end. ``to_width``: they close to the width
        # that squeezes the node by ``squeeze`` instead, and the force is what each engine's
        # contact makes of it (the demo before grip forces).
        if to_width:
            if grip_force is not None:
                raise ParameterError("grip_force", grip_force, "must be None with to_width")
            self.grip_force = None
        else:
            self.grip_force = spec.check_force(
                spec.default_force if grip_force is None else grip_force
            )
        if self.grip_force is not None:
            self.phases = [
                dataclasses.replace(ph, opening=spec.stroke_min) if ph.name in GRIPPING else ph
                for ph in self.phases
            ]
        first = self.phases[0]
        self.start = dataclasses.replace(first, name="start", duration=0.0)
        self.gripper = Gripper(spec, first.position, first.quaternion, first.opening, finger_speed)
        # The model simulated whole (every collision geom of it, on its own joints) where
        # the engine can (KinematicModels: MuJoCo); else its pads as kinematic bodies.
        a = spec.articulation
        can = a is not None and isinstance(sim, KinematicModels)
        if whole_model and not can:
            raise UnsupportedSceneError(
                f"whole_model: gripper {spec.name!r} on engine {sim.engine!r} needs a model "
                "read from its package and an engine with kinematic models (mujoco)"
            )
        self.model: int | None = None  # the model's index among the engine's (whole)
        self.pads: list[int] = []  # the pads' indices among the engine's kinematic bodies
        meshes = spec.pad_meshes is not None and isinstance(sim, KinematicMeshes)
        if can and whole_model is not False:
            pos, q, joints = self.gripper.model_pose()
            self.model = sim.add_kinematic_model(a.text, pos, q, joints, a.sides, "gripper")
        elif meshes:  # a fitted pad as its finger's collision mesh (convex)
            pos, quat = self.gripper.pad_poses()
            self.pads = [
                sim.add_kinematic_mesh(v, p, q, spec.pad_friction, f"pad_{i}")
                for i, (v, p, q) in enumerate(zip(spec.pad_meshes, pos, quat, strict=True))
            ]
        else:
            self.pads = [
                sim.add_kinematic_box(h, p, q, spec.pad_friction, f"pad_{i}")
                for i, (h, p, q) in enumerate(self.gripper.pad_boxes())
            ]
        # what touches the cloth: "whole model", "pad meshes" or "pad boxes"
        self.fingers = (
            "whole model" if self.model is not None else "pad meshes" if meshes else "pad boxes"
        )
        self.pad_squeeze = 0.0  # the force the pads squeezed with over the last step [N]
        self._hold_squeeze: list[float] = []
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
        p = self.sim.state().node_positions[self.node]
        rel = rotation(self.gripper.quaternion).inv().apply(p - self.gripper.position)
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
        ph = self.phases[i]
        self.gripper.command(ph.opening, force=self.grip_force if ph.name in GRIPPING else None)
        self.gripper.set_pose(pos, q)
        self.gripper.update(dt, self.pad_squeeze)
        if self.model is not None:
            self.sim.set_kinematic_model_target(self.model, *self.gripper.model_pose())
        else:
            for pad, p, pq in zip(self.pads, *self.gripper.pad_poses(), strict=True):
                self.sim.set_kinematic_target(pad, p, pq)
        self.sim.step(1)
        check_state(self.sim)  # a blow-up ends the grasp with its cause, not NaN results
        forces = self.pad_forces()
        mags = np.linalg.norm(forces, axis=1)
        self.last_forces = mags
        self.pad_squeeze = self.gripper.squeeze(forces)
        self.peak_force = max(self.peak_force, float(mags.max(initial=0.0)))
        if ph.name == "rotate":
            self._hold_forces.append(float(mags.max(initial=0.0)))
            self._hold_squeeze.append(self.pad_squeeze)
        if self.done:
            self._mark(self.phases[i].name)
        self._wall += time.perf_counter() - t0
        self._steps += 1

    def pad_forces(self) -> np.ndarray:
        """(2, 3) contact force on each finger over the last step [N]: on its pad box, or on
        every body of the model that moves with that pad (``spec.articulation.sides``)."""
        if self.model is not None:
            return self.sim.kinematic_model_forces(self.model)[0]
        return self.sim.kinematic_contact_forces()[0][self.pads]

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
        held = float(np.mean(self._hold_squeeze)) if self._hold_squeeze else 0.0
        return GraspResult(
            gripper=self.spec.name,
            node=self.node,
            lift_commanded=self.lift,
            lift_achieved=lifted,
            slip=slip,
            peak_contact_force=self.peak_force,
            hold_contact_force=hold,
            grip_force=self.grip_force,
            hold_grip_force=held,
            grip_force_reached=(
                None if (f := self.grip_force) is None else abs(held - f) <= 0.1 * f
            ),
            drop_height=drop,
            released=drop < self.lift / 4,
            sim_time=self._steps * self.sim.scene.dt,
            steps=self._steps,
            wall_time=self._wall,
            fingers=self.fingers,
        )


def grasp_options(engine: str, options: dict[str, Any] | None = None) -> dict[str, Any]:
    """The options a grasp runs ``engine`` with: the engine's ``GRASP_OPTIONS`` (what it
    needs to hold a cloth by friction, where its defaults do not), under ``options``."""
    from springmesh.engines import grasp_options as engine_grasp_options

    return {**engine_grasp_options(engine), **(options or {})}


def start_grasp(
    spec: GripperSpec,
    lift: float = 0.10,
    finger_speed: float | None = None,
    engine: str = DEFAULT_ENGINE,
    options: EngineOptions | dict[str, Any] | None = None,
    scene: Scene | None = None,
    settle_steps: int = 30,
    grip_force: float | None = None,
    to_width: bool = False,
    whole_model: bool | None = None,
) -> GraspRun:
    """The demo on an engine: the cloth (``scene``, default :func:`cloth_scene`) settled on
    the ground for ``settle_steps``, then the scripted grasp ready to step. ``options``
    None: the engine's ``GRASP_OPTIONS`` where it has them (see :func:`grasp_options`).
    ``grip_force`` [N] (default: the gripper's), ``to_width`` and ``whole_model``: see
    :class:`GraspRun`."""
    if grip_force is not None:
        spec.check_force(grip_force)  # refused before the engine builds the cloth
    sim = build(
        scene or cloth_scene(), engine, grasp_options(engine) if options is None else options
    )
    if not isinstance(sim, KinematicBodies):  # refused before the cloth is stepped
        GraspRun(sim, spec, lift=lift)
    sim.step(settle_steps)
    return GraspRun(
        sim, spec, lift=lift, finger_speed=finger_speed, grip_force=grip_force,
        to_width=to_width, whole_model=whole_model,
    )  # fmt: skip
