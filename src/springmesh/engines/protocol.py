"""The engine seam: what every engine's simulation provides, and its optional capabilities.

Everything above the engines (rest detection, measurements, experiments, the reproduction,
the viewer, the gripper) uses only these protocols. A capability is a small protocol of its
own, checked with ``isinstance(sim, RuntimeEdits)``; an engine that lacks one simply does not
implement it.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from springmesh.scene import RigidObject, Scene


def _frozen(a: np.ndarray) -> np.ndarray:
    out = np.array(a, dtype=np.float64 if a.dtype != bool else bool, copy=True)
    out.flags.writeable = False
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class State:
    """A snapshot of a simulation, numpy arrays in topology (and object) order, read-only.

    Objects are the scene's, then those added at run time (see ``Simulation.objects``).
    """

    time: float  # simulated time [s]
    node_positions: np.ndarray  # (N, 3) node centres [m]
    node_velocities: np.ndarray  # (N, 3) [m/s]
    node_pinned: np.ndarray  # (N,) bool: held now (the scene's fixed nodes and run-time pins)
    object_poses: np.ndarray  # (K, 7) position (3) then quaternion (w, x, y, z)
    object_velocities: np.ndarray  # (K, 6) linear [m/s] then angular [rad/s]

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                object.__setattr__(self, f.name, _frozen(v))
        object.__setattr__(self, "time", float(self.time))


@dataclasses.dataclass(frozen=True)
class EngineOptions:
    """Base of every engine's typed options: a frozen dataclass of plain values."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@runtime_checkable
class Simulation(Protocol):
    """A running simulation of one scene."""

    engine: ClassVar[str]  # the registered name
    options: EngineOptions  # what it was built with
    scene: Scene  # the scene it was built from: never replaced

    @property
    def objects(self) -> tuple[RigidObject, ...]:
        """The rigid objects simulated now: the scene's, then any added at run time."""

    @property
    def time(self) -> float:
        """Simulated time [s]."""

    def step(self, n: int = 1) -> None:
        """Advance n fixed steps of scene.dt."""

    def state(self) -> State:
        """A frozen snapshot of the current state."""

    def contact_forces(self) -> np.ndarray:
        """(K, 3) net contact force on each object over the last step [N]."""

    def set_node_forces(self, forces: np.ndarray | None) -> None:
        """External forces (N, 3) [N] on the nodes at every step until changed; None: none."""

    def node_forces(self) -> np.ndarray:
        """(N, 3) the external node forces applied now [N]."""


@runtime_checkable
class RuntimeEdits(Protocol):
    """Changes to a running simulation (the viewer): drop an object, pin, unpin, drag."""

    def add_object(
        self, obj: RigidObject, position: tuple[float, float, float] | None = None
    ) -> int:
        """Add a rigid object (at ``position``, or just above the mesh); its object index."""

    def set_node_pinned(self, index: int, pinned: bool) -> None:
        """Pin a node where it is, or release it (the scene's fixed nodes cannot be)."""

    def move_pinned_node(self, index: int, position: np.ndarray) -> None:
        """Drag a pinned node: it reaches ``position`` over the next step."""


@runtime_checkable
class KinematicBodies(Protocol):
    """Kinematic boxes that push nodes and objects (gripper pads) and feel the contact."""

    def add_kinematic_box(
        self,
        half_size: np.ndarray | tuple[float, float, float],
        position: np.ndarray | tuple[float, float, float],
        quaternion: np.ndarray | tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
        friction: float = 1.0,
        name: str = "pad",
    ) -> int:
        """A kinematic box; its index among the kinematic boxes."""

    def set_kinematic_target(
        self,
        index: int,
        position: np.ndarray | tuple[float, float, float],
        quaternion: np.ndarray | tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
    ) -> None:
        """Where box ``index`` will be after the next step (moved there, not teleported)."""

    def kinematic_poses(self) -> np.ndarray:
        """(P, 7) poses of the kinematic boxes."""

    def kinematic_contact_forces(self) -> tuple[np.ndarray, list[set[int]]]:
        """(P, 3) contact force on each box over the last step [N], and the nodes it touched."""


CAPABILITIES: dict[str, type] = {
    "runtime-edits": RuntimeEdits,
    "kinematic-bodies": KinematicBodies,
}


def capabilities_of(sim_or_class: Any) -> tuple[str, ...]:
    """Names of the capabilities a simulation (or its class) implements."""
    out = []
    for name, proto in CAPABILITIES.items():
        methods = [
            m for m in proto.__dict__ if not m.startswith("_") and callable(proto.__dict__[m])
        ]
        if all(callable(getattr(sim_or_class, m, None)) for m in methods):
            out.append(name)
    return tuple(out)
