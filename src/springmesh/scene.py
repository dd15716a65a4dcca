"""A scene: topology + material + pins + rigid objects + world settings. Engine-free.

Engines read a Scene and build a simulation from it; nothing here knows PhysX or MuJoCo.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from springmesh import links
from springmesh.errors import (
    ParameterError,
    check_positive,
    check_real,
    check_sequence,
    check_vector,
    scalar,
)
from springmesh.material import Material
from springmesh.topology import Topology

GRAVITY = 9.81  # m/s^2, as in the original project
DT = 0.01  # s, the paper's fixed step


def _check_name(name: object) -> None:
    if not isinstance(name, str) or not name:
        raise ParameterError("name", name, "must be a non-empty text")


def _check_body(o) -> None:
    """Shared checks of a rigid object: mass, material, pose (normalised in place); its
    numbers stored as floats."""
    for field in ("mass", "friction", "bounciness"):
        v = check_positive(field, getattr(o, field), allow_zero=field != "mass")
        object.__setattr__(o, field, v)
    if o.bounciness > 1:
        raise ParameterError("bounciness", o.bounciness, "must be in [0, 1]")
    _check_name(o.name)
    pos, q = _pose(o.position, o.quaternion)
    object.__setattr__(o, "position", pos)
    object.__setattr__(o, "quaternion", q)


def _pose(position: Sequence[float] | None, quat: Sequence[float]) -> tuple:
    p = None if position is None else check_vector("position", position, 3)
    allowed = "must be four finite numbers (w, x, y, z), not all zero"
    q = np.array(check_vector("quaternion", quat, 4, allowed))
    with np.errstate(over="ignore"):  # a huge quaternion's norm: refused just below
        norm = np.linalg.norm(q)
    if not (np.isfinite(norm) and norm > 0):
        raise ParameterError("quaternion", quat, allowed)
    return p, tuple(float(x) for x in q / norm)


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
        raw = scalar(self.edge)
        if isinstance(raw, (list, tuple, np.ndarray)):
            items = check_sequence("edge", raw, 3, "must be one length or three [m]")
            edge: float | tuple[float, ...] = tuple(check_positive("edge", v) for v in items)
        else:
            edge = check_positive("edge", raw)
        object.__setattr__(self, "edge", edge)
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
        object.__setattr__(self, "radius", check_positive("radius", self.radius))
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

    def __post_init__(self) -> None:
        object.__setattr__(self, "height", check_real("height", self.height))
        object.__setattr__(
            self, "friction", check_positive("friction", self.friction, allow_zero=True)
        )
        _check_name(self.name)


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
        if not isinstance(self.topology, Topology):
            raise ParameterError("topology", type(self.topology).__name__, "must be a Topology")
        if not isinstance(self.material, Material):
            raise ParameterError("material", self.material, "must be a Material")
        if self.ground is not None and not isinstance(self.ground, Ground):
            raise ParameterError("ground", self.ground, "must be a Ground or None")
        for name in ("dt", "gravity", "drop_gap"):
            v = check_positive(name, getattr(self, name), allow_zero=name != "dt")
            object.__setattr__(self, name, v)
        objects = check_sequence(
            "objects", self.objects, None, "must be a list of Box or Sphere instances"
        )
        object.__setattr__(self, "objects", tuple(objects))
        for o in self.objects:
            if not isinstance(o, (Box, Sphere)):
                raise ParameterError("objects", o, "must be Box or Sphere instances")
        if self.pins is not None:
            pins = np.asarray(self.pins)
            if pins.dtype != bool:  # indices
                if pins.size and (pins.dtype.kind not in "iu"):
                    whole = pins.dtype.kind == "f" and np.isfinite(pins).all()
                    if not (whole and (pins == np.round(pins)).all()):
                        raise ParameterError("pins", self.pins, "must be node indices")
                mask = np.zeros(self.topology.n_nodes, bool)
                # in range before the cast: a whole float past int64 (1e300) would wrap
                if pins.size and (pins.min() < 0 or pins.max() >= self.topology.n_nodes):
                    raise ParameterError("pins", "index out of range", "must be node indices")
                idx = pins.astype(np.int64).ravel()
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

    def stiffest_link(self) -> tuple[float, float]:
        """The stiffest link's k [N/m] and dt*sqrt(k/m) of a node on it: the step against the
        fastest spring (above about 1, an explicit or position-based solver under-delivers
        it). Engines' diagnostics and rest.stability_hint read it here."""
        k_max = links.model(self.topology, self.material).stiffest() or self.material.k
        return k_max, self.dt * math.sqrt(k_max / self.material.node_mass)

    def acting_links(self) -> np.ndarray:
        """Indices of the links that can act: all but those between two fixed nodes, which
        engines leave out (nothing they do moves either end)."""
        a, b = self.topology.links.T
        fixed = self.fixed
        return np.flatnonzero(~(fixed[a] & fixed[b]))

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
