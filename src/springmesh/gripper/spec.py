"""Parallel-jaw grippers: the originals' presets, from their data sheets."""

from __future__ import annotations

import dataclasses

import numpy as np

from springmesh.errors import ParameterError, check_choice, check_positive

PAD_COLOR = (0.35, 0.35, 0.40)  # how every view draws the pads and the palm
PALM_COLOR = (0.20, 0.20, 0.24)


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


GRIPPERS: tuple[str, ...] = tuple(PRESETS)


def preset(name: str) -> GripperSpec:
    return PRESETS[check_choice("gripper", name, GRIPPERS)]
