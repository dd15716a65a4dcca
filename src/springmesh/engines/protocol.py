"""The engine seam: what every engine's simulation provides, and its optional capabilities.

Everything above the engines (rest detection, measurements, experiments, the reproduction,
the viewer, the gripper) uses only these protocols. A capability is a small protocol of its
own, checked with ``isinstance(sim, RuntimeEdits)``; an engine that lacks one simply does not
implement it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from springmesh.errors import ParameterError, check_index, check_positive, scalar
from springmesh.scene import Box, RigidObject, Scene, Sphere, place_above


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
    """Base of every engine's typed options: a frozen dataclass of plain values. Each engine's
    ``__post_init__`` checks its fields, then calls ``_store_plain``."""

    def _store_plain(self) -> None:
        """Numpy scalars and 0-d arrays that passed the checks, stored as the Python values
        they hold (an option is written into reports, JSON and cache keys)."""
        for f in dataclasses.fields(self):
            v = scalar(getattr(self, f.name))
            if isinstance(v, np.generic):
                v = v.item()
            elif isinstance(v, str):
                v = str(v)
            object.__setattr__(self, f.name, v)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@runtime_checkable
class Diagnostics(Protocol):
    """What a simulation's optional ``diagnostics`` attribute is (StepDiagnostics, msd's own
    counts): where the answer is not to be trusted, and everything as a plain dict."""

    @property
    def warnings(self) -> tuple[str, ...]: ...

    def to_dict(self) -> dict[str, Any]: ...


def diagnostics_of(sim: Any) -> Diagnostics | None:
    """The simulation's diagnostics, or None where its engine keeps none."""
    d = getattr(sim, "diagnostics", None)
    return d if isinstance(d, Diagnostics) else None


@dataclasses.dataclass(frozen=True)
class StepDiagnostics:
    """What an engine that steps with a fixed method can say about how far to trust its
    answer (a simulation's optional ``diagnostics``; experiments add ``warnings`` to a run's
    reason). ``stiffness``: h*sqrt(k_max/m) of the stiffest link at the engine's own step."""

    stiffness: float
    warnings: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"stiffness": self.stiffness, "warnings": list(self.warnings)}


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


@runtime_checkable
class KinematicMeshes(Protocol):
    """Kinematic bodies of a convex shape (a gripper's fitted pad: its finger's collision
    mesh), among the kinematic boxes: moved, posed and felt by the same index."""

    def add_kinematic_mesh(
        self,
        vertices: np.ndarray,
        position: np.ndarray | tuple[float, float, float],
        quaternion: np.ndarray | tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
        friction: float = 1.0,
        name: str = "pad",
    ) -> int:
        """The convex hull of ``vertices`` (V, 3) in its own frame, at the pose; its index
        among the kinematic bodies (KinematicBodies' boxes)."""


@runtime_checkable
class KinematicModels(Protocol):
    """Articulated models read whole (a gripper's own MJCF or URDF) moved kinematically: the
    root body to a pose and every named joint to a value after each step; their contacts
    felt per group of bodies (a gripper's two fingers)."""

    def add_kinematic_model(
        self,
        text: str,
        position: np.ndarray | tuple[float, float, float],
        quaternion: np.ndarray | tuple[float, float, float, float],
        joints: Mapping[str, float],
        groups: Sequence[Sequence[str]],
        name: str = "model",
    ) -> int:
        """The model in ``text`` with its root body at the pose and its ``joints`` at their
        values (the rest at zero); ``groups``: body names whose contact forces are summed."""

    def set_kinematic_model_target(
        self,
        index: int,
        position: np.ndarray | tuple[float, float, float],
        quaternion: np.ndarray | tuple[float, float, float, float],
        joints: Mapping[str, float],
    ) -> None:
        """Where model ``index``'s root and joints will be after the next step."""

    def kinematic_model_forces(self, index: int) -> tuple[np.ndarray, list[set[int]]]:
        """(G, 3) contact force on each group of model ``index`` over the last step [N],
        and the nodes each group touched."""


@runtime_checkable
class KinematicPaths(Protocol):
    """Kinematic boxes moved along a path of many steps in one call (a gripper's path over an
    action), where an engine can do without a call a step; :func:`step_along` falls back to
    one target and one step at a time elsewhere."""

    def step_kinematic(self, positions: np.ndarray, quaternions: np.ndarray) -> None:
        """len(positions) steps; after step s, box p is at positions[s, p] (S, P, 3) with
        orientation quaternions[s, p] (S, P, 4)."""


def step_along(sim: Any, positions: np.ndarray, quaternions: np.ndarray) -> None:
    """Step ``sim`` (KinematicBodies) len(positions) times, kinematic box p reaching
    positions[s, p] and quaternions[s, p] after step s: in one call where the engine has
    KinematicPaths, else a target and a step at a time (the same motion)."""
    if isinstance(sim, KinematicPaths):
        sim.step_kinematic(positions, quaternions)
        return
    positions, quaternions = check_path(positions, quaternions, len(sim.kinematic_poses()))
    for pos, quat in zip(positions, quaternions, strict=True):
        for p in range(len(pos)):
            sim.set_kinematic_target(p, pos[p], quat[p])
        sim.step(1)


def check_path(positions: Any, quaternions: Any, boxes: int) -> tuple[np.ndarray, np.ndarray]:
    """A kinematic path's arrays: (S, boxes, 3) finite positions, (S, boxes, 4) unit
    quaternions (normalised here), the same S."""
    p, q = np.asarray(positions, float), np.asarray(quaternions, float)
    if p.ndim != 3 or p.shape[1:] != (boxes, 3) or not np.isfinite(p).all():
        raise ParameterError("positions", f"shape {p.shape}", f"must be finite (S, {boxes}, 3)")
    if q.shape != (len(p), boxes, 4) or not np.isfinite(q).all():
        shape = (len(p), boxes, 4)
        raise ParameterError("quaternions", f"shape {q.shape}", f"must be finite {shape}")
    norm = np.linalg.norm(q, axis=2, keepdims=True)
    if (norm == 0).any():
        raise ParameterError("quaternions", "a zero quaternion", "must be unit quaternions")
    return p, q / norm


@runtime_checkable
class Tearing(Protocol):
    """Links that break (the material's break_strain / break_force) and stay broken."""

    def broken_links(self) -> np.ndarray:
        """(M,) bool in topology link order: the links broken so far."""


@runtime_checkable
class LinkForces(Protocol):
    """The links' forces as the engine applies them, read back from its own joints, tendons
    or arrays, link by link: what the contract sets against the link model (``links``)."""

    def node_rotations(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, 4) node orientations (w, x, y, z) and (N, 3) world angular velocities [rad/s]
        (the identity and zeros where nodes do not turn)."""

    def link_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """(M, 3) each link's spring force and (M, 3) its damper's force on its child (its
        first node), world frame [N], in topology link order, at the current state; NaN for
        a link the engine did not build (both ends fixed). The spring part is the link's
        static law (for a Configurable Joint: its linear drive and soft limit), the damper
        part its damping of the link's rate."""


def unturned(n: int) -> tuple[np.ndarray, np.ndarray]:
    """``LinkForces.node_rotations`` of ``n`` nodes that do not turn: identities, zeros."""
    return np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), np.zeros((n, 3))


CAPABILITIES: dict[str, type] = {
    "runtime-edits": RuntimeEdits,
    "kinematic-bodies": KinematicBodies,
    "kinematic-paths": KinematicPaths,
    "kinematic-models": KinematicModels,
    "kinematic-meshes": KinematicMeshes,
    "tearing": Tearing,
    "link-forces": LinkForces,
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


def distribution_version(package: str) -> str:
    """The installed version of an engine's package, or "not installed"."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(package)
    except PackageNotFoundError:  # pragma: no cover - only without the package
        return "not installed"


def bouncing_part(scene: Scene) -> str | None:
    """What in ``scene`` bounces ("the material" or "object 'name'"), or None: for engines
    whose contacts are inelastic, to refuse by name."""
    if scene.material.bounciness > 0:
        return "the material"
    bouncy = [o.name for o in scene.objects if o.bounciness > 0]
    return f"object {bouncy[0]!r}" if bouncy else None


# -- the arguments every engine checks the same way ------------------------------------------
def check_point(name: str, value: Any) -> np.ndarray:
    """Three finite numbers (a position) as a float array."""
    p = np.asarray(value, dtype=float)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise ParameterError(name, value, "must be three finite numbers")
    return p


def check_quaternion(value: Any) -> np.ndarray:
    """Four finite numbers (w, x, y, z), not all zero, normalised."""
    q = np.asarray(value, dtype=float)
    if q.shape != (4,) or not np.isfinite(q).all() or not np.linalg.norm(q) > 0:
        raise ParameterError("quaternion", value, "must be four finite numbers (w, x, y, z)")
    return q / np.linalg.norm(q)


def check_node_forces(forces: Any, n_nodes: int) -> np.ndarray:
    """External node forces: a finite (N, 3) array."""
    f = np.array(forces, dtype=float)
    if f.shape != (n_nodes, 3) or not np.isfinite(f).all():
        raise ParameterError("forces", f"array of shape {f.shape}", "must be finite (N, 3)")
    return f


def check_hull(vertices: Any, friction: float) -> np.ndarray:
    """A kinematic mesh's (V, 3) finite vertices spanning a volume (V >= 4), and its friction."""
    v = np.asarray(vertices, float)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4 or not np.isfinite(v).all():
        raise ParameterError("vertices", f"shape {v.shape}", "must be (V >= 4, 3) finite numbers")
    if np.linalg.matrix_rank(v[1:] - v[0], tol=1e-9) < 3:
        raise ParameterError("vertices", f"{len(v)} points", "must span a volume (not flat)")
    check_positive("friction", friction, allow_zero=True)
    return v


def check_pad(half_size: Any, friction: float) -> np.ndarray:
    """A kinematic box's half sizes (three finite numbers > 0) and friction (>= 0)."""
    h = np.asarray(half_size, dtype=float)
    if h.shape != (3,) or not (np.isfinite(h).all() and (h > 0).all()):
        raise ParameterError("half_size", half_size, "must be three finite numbers > 0")
    check_positive("friction", friction, allow_zero=True)
    return h


def check_pin_edit(sim: Simulation, index: int, pinned: bool | None = None) -> int:
    """A node index for set_node_pinned (``pinned`` given) or move_pinned_node (None)."""
    s = sim.state()
    check_index("node", index, len(s.node_pinned))
    if pinned is None and not s.node_pinned[index]:
        raise ParameterError("node", index, "must be pinned before it can be dragged")
    if pinned is False and sim.scene.fixed[index]:
        raise ParameterError("node", index, "is fixed by the material and cannot be released")
    return int(index)


def drop_position(
    sim: Simulation, obj: RigidObject, position: tuple[float, float, float] | None
) -> np.ndarray:
    """Where add_object puts ``obj``: at ``position``, or placed above the mesh and the
    objects as they are now (scene.place_above, the one placement rule)."""
    if not isinstance(obj, (Box, Sphere)):
        raise ParameterError("object", obj, "must be a Box or a Sphere")
    if position is not None:
        return check_point("position", position)
    s = sim.state()
    tops = [p[2] + o.half_height for p, o in zip(s.object_poses, sim.objects, strict=True)]
    r = sim.scene.material.radius(sim.scene.topology)
    return place_above(s.node_positions, r, obj, max(tops, default=None), sim.scene.drop_gap)
