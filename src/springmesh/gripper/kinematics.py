"""The gripper's kinematics: pad poses from the hand pose and the finger opening.

Hand frame: the pads close along the hand's x axis, the fingers point along its -z axis
(identity orientation: a gripper pointing straight down), and the hand position is the tool
centre point (TCP) midway between the pads' centres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from springmesh.errors import ParameterError
from springmesh.gripper.spec import GripperSpec
from springmesh.rotations import quat_rotate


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
