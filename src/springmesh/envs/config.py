"""An environment's settings: the keyword arguments of ``gymnasium.make``, checked by name.

Common settings are here (EnvConfig); each task adds its own (a dataclass in ``tasks``). A
bad name or value is refused with a ParameterError that names it, before anything is built.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from springmesh import engines
from springmesh.errors import (
    ParameterError,
    check_choice,
    check_int,
    check_positive,
    check_sequence,
    check_vector,
    describe,
)
from springmesh.gripper import GRIPPERS
from springmesh.material import Material

OBS_MODES = ("state", "points", "rgb")
RENDER_MODES = ("rgb_array",)
MAX_ACTION_REPEAT = 1000
MAX_HORIZON = 1_000_000


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """The settings every task shares. ``None``: the task's own default."""

    cells: tuple[int, int] | None = None  # cells per side
    size: tuple[float, float] | None = None  # [m]
    # None: the task's material; a dict of Material fields over it; a Material; or the name of
    # a calibrated preset (springmesh calibrate --list: cotton, silicone, foam, ...).
    material: str | Mapping[str, Any] | Material | None = None
    gripper: str = GRIPPERS[0]
    engine: str = "msd"  # the fastest here and the one whose answer is bit-identical per seed
    engine_options: Mapping[str, Any] | None = None
    friction: float | None = None  # the nodes' and the ground's friction
    horizon: int | None = None  # env steps before truncation
    action_repeat: int = 5  # physics steps (of the scene's dt) per env step
    obs_mode: str = "state"
    keypoints: int = 5  # state obs: a keypoints x keypoints subsample of the top layer
    width: int = 128  # rgb obs and render size [px]
    height: int = 128
    render_mode: str | None = None
    # Per reset, Material fields drawn uniformly in [low, high]: {"k": (30.0, 80.0)}.
    randomize: Mapping[str, tuple[float, float]] | None = None
    hand_speed: float = 0.15  # hand translation at |action| = 1 [m/s]
    yaw_speed: float = 1.0  # hand yaw rate at |action| = 1 [rad/s]
    squeeze: float = 0.3  # closed grip = node diameter * (1 - squeeze)
    # the hand's grip force [N], within the gripper's range: its fingers close all the way
    # and the force stops them (squeeze is then unused); None: they close to the grip
    grip_force: float | None = None

    def __post_init__(self) -> None:
        if self.cells is not None:
            cells = check_sequence("cells", self.cells, 2, "must be two whole numbers >= 1")
            object.__setattr__(self, "cells", tuple(check_int("cells", c, 1) for c in cells))
        if self.size is not None:
            size = check_vector("size", self.size, 2, "must be two lengths [m]")
            object.__setattr__(self, "size", tuple(check_positive("size", s) for s in size))
        m = self.material
        if not (m is None or isinstance(m, (str, Mapping, Material))):
            raise ParameterError(
                "material", m, "must be a preset name, a dict of Material fields or a Material"
            )
        if isinstance(m, str):
            from springmesh.calibration import PRESETS

            check_choice("material", m, tuple(PRESETS))
        check_choice("gripper", self.gripper, GRIPPERS)
        check_choice("engine", self.engine, engines.ENGINES)
        if self.engine_options is not None and not isinstance(self.engine_options, Mapping):
            raise ParameterError("engine_options", self.engine_options, "must be a dict")
        if self.friction is not None:
            check_positive("friction", self.friction, allow_zero=True)
        if self.horizon is not None:
            h = check_int("horizon", self.horizon, 1)
            if h > MAX_HORIZON:
                raise ParameterError("horizon", h, f"must be at most {MAX_HORIZON}")
        r = check_int("action_repeat", self.action_repeat, 1)
        if r > MAX_ACTION_REPEAT:
            raise ParameterError("action_repeat", r, f"must be at most {MAX_ACTION_REPEAT}")
        check_choice("obs_mode", self.obs_mode, OBS_MODES)
        kp = check_int("keypoints", self.keypoints, 1)
        if kp > 64:
            raise ParameterError("keypoints", kp, "must be at most 64 per side")
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 16 <= v <= 4096:
                raise ParameterError(name, v, "must be an integer number of pixels in 16..4096")
        if self.render_mode is not None:
            check_choice("render_mode", self.render_mode, RENDER_MODES)
        check_positive("hand_speed", self.hand_speed)
        check_positive("yaw_speed", self.yaw_speed)
        if self.grip_force is not None:
            check_positive("grip_force", self.grip_force)
        s = check_positive("squeeze", self.squeeze)
        if s >= 1:
            raise ParameterError("squeeze", s, "must be a fraction in (0, 1)")
        object.__setattr__(self, "randomize", check_randomize(self.randomize))


def check_randomize(value: Any) -> dict[str, tuple[float, float]] | None:
    """{Material field: (low, high)} with finite low <= high."""
    if value is None:
        return None
    if not isinstance(value, Mapping):
        raise ParameterError("randomize", value, "must be a dict {material field: (low, high)}")
    fields = {f.name: f for f in dataclasses.fields(Material)}
    out = {}
    for name, bounds in value.items():
        if name not in fields or not isinstance(getattr(Material(), name), float):
            numeric = sorted(n for n in fields if isinstance(getattr(Material(), n), float))
            raise ParameterError(
                "randomize", name, "must name numeric material fields: " + ", ".join(numeric)
            )
        lo, hi = check_vector(f"randomize[{name!r}]", bounds, 2, "must be (low, high)")
        try:
            lo, hi = float(lo), float(hi)
        except (TypeError, ValueError):
            raise ParameterError(f"randomize[{name!r}]", bounds, "must be two numbers") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ParameterError(
                f"randomize[{name!r}]", describe(bounds), "must be finite with low <= high"
            )
        out[name] = (lo, hi)
    return out


def split_kwargs(kwargs: Mapping[str, Any], task_type: type, env_id: str) -> tuple[EnvConfig, Any]:
    """The common settings and the task's own, from ``make``'s keyword arguments; an unknown
    name is refused with the names allowed."""
    common = {f.name for f in dataclasses.fields(EnvConfig)}
    own = {f.name for f in dataclasses.fields(task_type)}
    unknown = sorted(set(kwargs) - common - own)
    if unknown:
        raise ParameterError(
            unknown[0], kwargs[unknown[0]],
            f"is not a setting of {env_id}; allowed: " + ", ".join(sorted(common | own)),
        )  # fmt: skip
    config = EnvConfig(**{k: v for k, v in kwargs.items() if k in common})
    return config, task_type(**{k: v for k, v in kwargs.items() if k in own})
