"""The gripper's kinematics: pad poses from the hand pose and the finger opening, and the
fingers' drive (to a position, or closing to a grip force and holding it).

Hand frame: the pads close along the hand's x axis, the fingers point along its -z axis
(identity orientation: a gripper pointing straight down), and the hand position is the tool
centre point (TCP), the pads' midpoint when closed. The pads' poses in it over the opening
are the spec's table (the model's linkage, or two boxes on a prismatic axis).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from springmesh.errors import ParameterError
from springmesh.gripper.spec import GripperSpec
from springmesh.rotations import quat_multiply, quat_rotate, rotation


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
        self.force: float | None = None  # the commanded grip force (None: to a position)
        self._last: tuple[float, float] | None = None  # the last (opening, squeeze)
        self._k: float | None = None  # the contact's measured stiffness [N/m]

    def set_pose(self, position: Sequence[float], quaternion: Sequence[float]) -> None:
        p, q = np.asarray(position, float), np.asarray(quaternion, float)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise ParameterError("hand position", position, "must be three finite numbers")
        if q.shape != (4,) or not np.isfinite(q).all() or np.linalg.norm(q) == 0:
            raise ParameterError("hand quaternion", quaternion, "must be four finite numbers")
        self.position, self.quaternion = p, q / np.linalg.norm(q)

    def command(
        self, opening: float, speed: float | None = None, force: float | None = None
    ) -> None:
        """Move the fingers to ``opening`` [m] at ``speed`` [m/s] (within the spec's ranges).
        With ``force`` [N], a closing command stops where the pads squeeze with that force and
        holds it there (as a real gripper's force setting does); ``opening`` is then the
        narrowest the fingers may go."""
        target = self.spec.check_opening(opening)
        if speed is not None:
            self.speed = self.spec.check_speed(speed)
        force = None if force is None else self.spec.check_force(force)
        if (target, force) != (self.target, self.force):  # a new command: measure afresh
            self._last, self._k = None, None
        self.target, self.force = target, force

    def update(self, dt: float, squeeze: float | None = None) -> None:
        """Advance the fingers by ``dt``. ``squeeze``: the force the pads press with now [N]
        (:meth:`squeeze`), which a force command needs."""
        gap = self.target - self.opening
        if self.force is None or gap >= 0 or squeeze is None:
            self.opening += math.copysign(min(abs(gap), self.speed * dt), gap)
            return
        self.opening = self._force_step(dt, max(float(squeeze), 0.0))

    def _force_step(self, dt: float, squeeze: float) -> float:
        """One step of the grip force controller: close at full speed until the pads touch,
        then a secant step on the measured force-opening curve toward the commanded force
        (each engine's contact makes its own curve; the force held is the command on all of
        them), limited to the finger speed."""
        step_max = self.speed * dt
        err = self.force - squeeze  # > 0: squeeze harder
        o = self.opening
        if squeeze <= 0:
            move = step_max
        else:
            k = None
            if self._last is not None:
                o0, f0 = self._last
                if abs(o0 - o) > 1e-9 and (squeeze - f0) * (o0 - o) > 0:
                    k = (squeeze - f0) / (o0 - o)  # [N/m], > 0
            if k is not None:
                self._k = k if self._k is None else 0.5 * (self._k + k)
            if self._k is None:  # the first contact: a tenth of the way at full speed
                move = 0.1 * step_max * math.copysign(1.0, err)
            else:
                move = 0.5 * err / self._k  # damped: contact curves stiffen as they close
            move = min(max(move, -step_max), step_max)
        self._last = (o, squeeze)
        return min(max(o - move, self.target, self.spec.stroke_min), self.spec.stroke_max)

    @property
    def moving(self) -> bool:
        return abs(self.target - self.opening) > 1e-12

    def pad_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """(2, 3) centres and (2, 4) orientations of the two pads in world coordinates (the
        +x pad first)."""
        return self._in_world(*self.spec.table.pads(self.opening))

    def _in_world(self, p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Poses in the hand frame, positions (..., 3) and quaternions (..., 4), carried by the
        hand into world coordinates."""
        world_q = quat_multiply(np.broadcast_to(self.quaternion, np.shape(q)), q)
        return self.position + rotation(self.quaternion).apply(p), world_q

    def pad_boxes(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Each pad as a box: (half size, centre, quaternion), for an engine's kinematic box."""
        pos, quat = self.pad_poses()
        return list(zip(self.spec.table.pad_half, pos, quat, strict=True))

    def pad_positions(self) -> np.ndarray:
        """(2, 3) centres of the two pads in world coordinates (+x pad first)."""
        return self.pad_poses()[0]

    def squeeze(self, forces: np.ndarray) -> float:
        """The force [N] the pads press with, from the (2, 3) contact forces on them: each
        pad's force along its closing direction (pad 0 is pushed toward +x), the two averaged.
        Friction (the weight a grasp carries) is across it and does not count."""
        x = quat_rotate(self.quaternion, np.array([1.0, 0.0, 0.0]))
        return float(max(0.0, (forces[0] @ x - forces[1] @ x) / 2))

    def palm(self) -> tuple[np.ndarray, np.ndarray]:
        """Centre and half size of the palm (a visual only: it never touches anything)."""
        t, w, length = self.spec.pad_size
        half = np.array([self.spec.stroke_max / 2 + t, 1.5 * w, 0.6 * t + 0.01])
        centre = self.position + quat_rotate(self.quaternion, [0.0, 0.0, length / 2 + half[2]])
        return centre, half

    def visual_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (V, 3) and quaternions (V, 4) of the model's visual meshes
        (``spec.table.visuals``): the table's poses at the fingers' opening, carried by the
        hand. Empty for a box preset."""
        return self._in_world(*self.spec.table.visual_poses(self.opening))

    def model_pose(self) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
        """The model's root body in world coordinates (position (3,), quaternion (4,)) and
        its coupled joints' values at the fingers' opening, for an engine that simulates the
        model whole (``spec.articulation``, which must be set)."""
        a = self.spec.articulation
        if a is None:
            raise ParameterError("gripper", self.spec.name, "has no model to simulate whole")
        at, turn = self._in_world(a.root_position, a.root_quaternion)
        return at, turn, a.joints(self.spec.table.drive_at(self.opening))

    def boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centres (3, 3), quaternions (3, 4), half sizes (3, 3) of the pads and the palm."""
        palm_c, palm_h = self.palm()
        pads, pad_q = self.pad_poses()
        centres = np.vstack([pads, palm_c])
        quats = np.vstack([pad_q, self.quaternion])
        halves = np.vstack([self.spec.table.pad_half, palm_h])
        return centres, quats, halves
