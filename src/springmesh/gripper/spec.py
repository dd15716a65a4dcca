"""Parallel-jaw grippers: the paper's three and the Franka hand, from their models where a
package ships one (gripper/models.py), else two box pads with the data sheet's figures."""

from __future__ import annotations

import dataclasses
import functools
import logging
from typing import Any

import numpy as np

from springmesh.errors import ParameterError, check_choice, check_positive
from springmesh.gripper import models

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
    force_min: float = 0.0  # the grip force the gripper can be set to [N]
    force_max: float = 100.0
    # From the model: the pads' poses over the opening (None: two box pads of pad_size).
    fingers: models.FingerTable | None = None
    model: ModelInfo | None = None
    # The model whole, for an engine that simulates it (None: a box preset).
    articulation: models.Articulation | None = None
    # Fitted pads' collision meshes (V, 3) in each pad's frame, for an engine with kinematic
    # meshes (None: the pads are boxes, the model's or the data sheet's).
    pad_meshes: tuple[np.ndarray, np.ndarray] | None = dataclasses.field(
        default=None,
        compare=False,  # arrays: the spec stays comparable and hashable
    )
    note: str = ""  # what a user should know (a fallback, a fitted box)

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
        check_positive("force_min", self.force_min, allow_zero=True)
        if self.force_max <= self.force_min:
            raise ParameterError("force_max", self.force_max, f"must be > {self.force_min}")

    def _check_range(
        self,
        name: str,
        value: float,
        lo: float,
        hi: float,
        unit: str,
        slack: float = 1e-12,  # past the ends: round-off in a computed width
        positive: bool = False,
    ) -> float:
        """``value`` as a float in lo..hi (and > 0 where ``positive``), else the refusal that
        names the parameter, the range and the gripper."""
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ParameterError(name, value, "must be a number") from None
        if not lo - slack <= v <= hi + slack or (positive and v <= 0):
            more = " and > 0" if positive else ""
            raise ParameterError(name, value, f"must be in {lo}..{hi} {unit}{more} ({self.name})")
        return v

    def check_opening(self, opening: float, name: str = "opening") -> float:
        return self._check_range(name, opening, self.stroke_min, self.stroke_max, "m")

    def check_speed(self, speed: float) -> float:
        return self._check_range("speed", speed, self.speed_min, self.speed_max, "m/s")

    def check_force(self, force: float, name: str = "grip_force") -> float:
        return self._check_range(
            name, force, self.force_min, self.force_max, "N", slack=0.0, positive=True
        )

    @property
    def default_force(self) -> float:
        """The grip force a grasp uses unless told: 20 N, within every gripper's range."""
        return min(max(DEFAULT_GRIP_FORCE, self.force_min), self.force_max)

    @property
    def pad_half_size(self) -> np.ndarray:
        """Half size of pad 0 in its own frame (every springmesh gripper's pads are alike)."""
        return self.table.pad_half[0].copy()

    @functools.cached_property
    def table(self) -> models.FingerTable:
        """The pads' poses in the hand frame over the opening: the model's, or two boxes'."""
        if self.fingers is not None:
            return self.fingers
        return models.box_table((self.stroke_min, self.stroke_max), np.asarray(self.pad_size) / 2)

    def describe(self) -> dict[str, Any]:
        """What ``springmesh grippers`` lists."""
        h = self.table.pad_half
        out: dict[str, Any] = {
            "name": self.name,
            "stroke": [self.stroke_min, self.stroke_max],
            "speed": [self.speed_min, self.speed_max],
            "force": [self.force_min, self.force_max],
            "pads": "box pads (data sheet)",
            "pad_half_size": [float(v) for v in h[0]],
            "pad_friction": self.pad_friction,
            "note": self.note,
        }
        if self.model is not None:
            out.update(self.model.describe())
            out["pads"] = "convex meshes / fitted boxes" if self.model.fitted else "model boxes"
        return out


@dataclasses.dataclass(frozen=True)
class ModelInfo:
    """Where a gripper's model was read from."""

    package: str
    version: str
    file: str
    license: str
    license_file: str
    repairs: tuple[str, ...]
    fitted: bool

    def describe(self) -> dict[str, Any]:
        return {
            "source": self.file, "package": self.package, "version": self.version,
            "license": self.license, "license_file": self.license_file,
            "repairs": list(self.repairs),
        }  # fmt: skip


DEFAULT_GRIP_FORCE = 20.0  # [N]


# The data sheets (stroke = total opening, speed of the opening, grip force): the box-pad
# presets, and what a model does not say (speed and force). The Franka hand's pads are the
# model's size. OnRobot RG2: no package ships a model (docs/grippers.md), so it stays a preset.
PRESETS: dict[str, GripperSpec] = {
    "robotiq-2f85": GripperSpec("robotiq-2f85", 0.0, 0.085, 0.020, 0.150,
                                force_min=20.0, force_max=235.0),
    "onrobot-rg2": GripperSpec("onrobot-rg2", 0.0, 0.100, 0.055, 0.180,
                               force_min=3.0, force_max=40.0,
                               note="no package ships an RG2 model: box pads, data sheet"),
    "abb-smart": GripperSpec("abb-smart", 0.0, 0.050, 0.005, 0.025, force_max=20.0),
    "franka-hand": GripperSpec("franka-hand", 0.0, 0.080, 0.010, 0.100,
                               pad_size=(0.008, 0.016, 0.016), force_max=140.0),
}  # fmt: skip


GRIPPERS: tuple[str, ...] = tuple(PRESETS)
_log = logging.getLogger(__name__)


@functools.cache
def preset(name: str) -> GripperSpec:
    """Gripper ``name``: from its model where the package that ships it is installed, else
    its box-pad preset, with a one-line note saying so."""
    base = PRESETS[check_choice("gripper", name, GRIPPERS)]
    if name not in models.MODELS:
        return base
    defn = models.MODELS[name]
    loaded = models.read(name)
    if loaded is None:
        note = (f"gripper {name}: {defn.source.package} is not installed, so its box-pad preset "
                f"stands in ({models.INSTALL_HINT})")  # fmt: skip
        _log.warning(note)
        return dataclasses.replace(base, note=note)
    t = loaded.table
    src = defn.source
    info = ModelInfo(src.package, src.version() or "?", src.path, src.license, src.license_file,
                     loaded.repairs, defn.fitted)  # fmt: skip
    half = t.pad_half[0]
    return dataclasses.replace(
        base,
        stroke_min=max(0.0, t.stroke[0]),  # a model whose pads overlap when shut closes to 0
        stroke_max=t.stroke[1],
        pad_size=tuple(float(v) for v in 2 * np.sort(half)),  # thickness, width, length
        pad_friction=loaded.pad_friction,
        fingers=t,
        model=info,
        articulation=loaded.articulation,
        pad_meshes=loaded.pad_meshes,
        note=defn.note,
    )
