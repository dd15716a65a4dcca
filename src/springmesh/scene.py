"""A scene: topology + material + pins + rigid objects + world settings. Engine-free.

Engines read a Scene and build a simulation from it; nothing here knows PhysX or MuJoCo.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from springmesh.errors import ParameterError, check_positive
from springmesh.material import Material
from springmesh.topology import Topology

GRAVITY = 9.81  # m/s^2, as in the original project
DT = 0.01  # s, the paper's fixed step


def _check_body(o) -> None:
    """Shared checks of a rigid object: mass, material, pose (normalised in place)."""
    check_positive("mass", o.mass)
    check_positive("friction", o.friction, allow_zero=True)
    check_positive("bounciness", o.bounciness, allow_zero=True)
    pos, q = _pose(o.position, o.quaternion)
    object.__setattr__(o, "position", pos)
    object.__setattr__(o, "quaternion", q)


def _pose(position: Sequence[float] | None, quat: Sequence[float]) -> tuple:
    if position is not None:
        p = np.asarray(position, dtype=float)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise ParameterError("position", position, "must be three finite numbers")
    q = np.asarray(quat, dtype=float)
    if q.shape != (4,) or not np.isfinite(q).all() or np.linalg.norm(q) == 0:
        raise ParameterError("quaternion", quat, "must be four finite numbers (w, x, y, z)")
    return (None if position is None else tuple(map(float, position))), tuple(q / np.linalg.norm(q))


@dataclasses.dataclass(frozen=True)
class Box:
    """A rigid cube (or box): the paper's loads. ``position`` None: centred above the mesh."""

    edge: float | tuple[float, float, float] = 1.0  # side length(s) [m]
    mass: float = 1.0  # [kg]
    friction: float = 0.6
    bounciness: float = 0.0
    position: tuple[float, float, float] | None = None  # centre [m]
    quaternion: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)  # (w, x, y, z)
    name: str = "box"

    def __post_init__(self) -> None:
        e = np.broadcast_to(np.asarray(self.edge, dtype=float), (3,))
        for v in e:
            check_positive("edge", v)
        object.__setattr__(
            self, "edge", tuple(map(float, e)) if np.ndim(self.edge) else float(e[0])
        )
        _check_body(self)

    @property
    def half_size(self) -> np.ndarray:
        return np.broadcast_to(np.asarray(self.edge, dtype=float), (3,)) / 2

    @property
    def half_height(self) -> float:
        return float(self.half_size[2])


@dataclasses.dataclass(frozen=True)
class Sphere:
    """A rigid ball. ``position`` None: centred above the mesh."""

    radius: float = 0.5
    mass: float = 1.0
    friction: float = 0.6
    bounciness: float = 0.0
    position: tuple[float, float, float] | None = None
    quaternion: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    name: str = "sphere"

    def __post_init__(self) -> None:
        check_positive("radius", self.radius)
        _check_body(self)

    @property
    def half_height(self) -> float:
        return float(self.radius)


@dataclasses.dataclass(frozen=True)
class Ground:
    """A static plane z = height, normal up."""

    height: float = -1.0
    friction: float = 0.6
    name: str = "ground"


RigidObject = Box | Sphere


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """Everything an engine needs to build a simulation."""

    topology: Topology
    material: Material = dataclasses.field(default_factory=Material)
    objects: tuple[RigidObject, ...] = ()
    ground: Ground | None = None
    pins: np.ndarray | None = None  # (N,) bool of fixed nodes; None: the material's choice
    gravity: float = GRAVITY  # magnitude, along -z
    dt: float = DT
    drop_gap: float = 0.01  # clearance between a placed object and the node spheres [m]

    def __post_init__(self) -> None:
        check_positive("dt", self.dt)
        check_positive("gravity", self.gravity, allow_zero=True)
        check_positive("drop_gap", self.drop_gap, allow_zero=True)
        object.__setattr__(self, "objects", tuple(self.objects))
        for o in self.objects:
            if not isinstance(o, (Box, Sphere)):
                raise ParameterError("objects", o, "must be Box or Sphere instances")
        if self.pins is not None:
            pins = np.asarray(self.pins)
            if pins.dtype != bool:  # indices
                mask = np.zeros(self.topology.n_nodes, bool)
                idx = pins.astype(np.int64).ravel()
                if idx.size and (idx.min() < 0 or idx.max() >= self.topology.n_nodes):
                    raise ParameterError("pins", "index out of range", "must be node indices")
                mask[idx] = True
                pins = mask
            if pins.shape != (self.topology.n_nodes,):
                raise ParameterError("pins", f"shape {pins.shape}", "must be one flag per node")
            pins = pins.copy()
            pins.flags.writeable = False
            object.__setattr__(self, "pins", pins)

    @property
    def fixed(self) -> np.ndarray:
        """(N,) bool: the nodes held in place."""
        return self.material.fixed_nodes(self.topology) if self.pins is None else self.pins

    def object_position(self, i: int) -> np.ndarray:
        """Start position of object i: its own, or placed above the mesh and the objects
        auto-placed before it (see :func:`place_above`)."""
        o = self.objects[i]
        if o.position is not None:
            return np.asarray(o.position, dtype=float)
        # Only the last auto-placed object below this one sets the stack's top (it sits on
        # all earlier ones), so the recursion is one chain, not a tree.
        below = [j for j in range(i) if self.objects[j].position is None]
        stack_top = None
        if below:
            j = below[-1]
            stack_top = float(self.object_position(j)[2]) + self.objects[j].half_height
        r = self.material.radius(self.topology)
        return place_above(self.topology.positions, r, o, stack_top, self.drop_gap)


def place_above(
    node_positions: np.ndarray,
    radius: float,
    obj: RigidObject,
    stack_top: float | None = None,
    gap: float = 0.01,
) -> np.ndarray:
    """Where an object is placed on a mesh: centred over the nodes' footprint, its bottom
    ``gap`` above the highest node sphere, or above ``stack_top`` (the top of the objects
    already there) if that is higher. The one placement rule of springmesh."""
    p = np.asarray(node_positions)
    centre = (p.max(axis=0) + p.min(axis=0)) / 2
    floor = float(p[:, 2].max()) + radius
    if stack_top is not None:
        floor = max(floor, stack_top)
    return np.array([centre[0], centre[1], floor + gap + obj.half_height])
