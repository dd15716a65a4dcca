"""The msd simulation: state as numpy arrays, one backward-Euler step per ``step``
(solver.py; contacts.py finds the contacts).

- node: a point mass with a sphere collider (the material's radius). Spring Joint nodes only
  translate (the force law of ``links`` holds their rotation frozen); Configurable Joint
  nodes also rotate (inertia 2/5 m r^2, as PhysX's spheres), unless freeze_rotation.
- Spring Joint: ``links.range_spring_1`` on w = x_b - x_a - offset: "axial" has offset 0 and
  the range [r, r]; "unity" has offset d0 (the start vector: anchors coincide at the start)
  and Unity's range with its tolerance. Its damper acts along w while the spring acts.
- Configurable Joint (child a, parent b): linear drive and soft limit on the anchor error in
  the parent's frame, their dampers, and the angular drive on the relative rotation.
- rigid boxes and spheres (and kinematic boxes, the gripper pads): 6-DoF bodies, two-way
  coupled with the nodes through contact; the ground is a plane.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

from springmesh import links, measure
from springmesh.engines.msd import Options
from springmesh.engines.msd import contacts as ct
from springmesh.engines.msd import solver as sv
from springmesh.engines.protocol import (
    State,
    check_node_forces,
    check_pad,
    check_pin_edit,
    check_point,
    check_quaternion,
    drop_position,
)
from springmesh.errors import ParameterError, check_index
from springmesh.scene import Box, RigidObject, Scene


@dataclasses.dataclass
class Diagnostics:
    """How the solver did, over all steps so far (a result it cannot trust says so here)."""

    steps: int = 0
    newton_iterations: int = 0
    cg_iterations: int = 0
    unconverged_steps: int = 0  # steps that hit max_newton / max_cg above the tolerance
    worst_residual: float = 0.0  # largest final residual of a step [m/s]
    max_penetration: float = 0.0  # deepest contact penetration seen [m]
    contacts: int = 0  # contact points in the last step
    node_radius: float = 0.0  # what a penetration is judged against [m]

    @property
    def warnings(self) -> tuple[str, ...]:
        """Where the answer is not to be trusted as it stands. At rest backward Euler is
        exact; what can spoil a rest state is a contact penalty too soft for its load."""
        r = self.node_radius
        if r > 0 and self.max_penetration > PENETRATION_WARNING * r:
            return (
                f"contacts penetrated {self.max_penetration:.3g} m, "
                f"{self.max_penetration / r:.0%} of the node radius: the contact penalty is "
                "too soft for this load (raise the msd option contact_stiffness)",
            )
        return ()

    def to_dict(self) -> dict:
        return dataclasses.asdict(self) | {"warnings": list(self.warnings)}


PENETRATION_WARNING = 0.1  # of the node radius
LOAD_STIFFENING = 10.0  # a node contact's stiffness under load: at most this x contact_stiffness


class _Bodies:
    """Rigid bodies as arrays (objects and kinematic boxes alike, in the order added)."""

    def __init__(self) -> None:
        self.shape = np.zeros(0, np.int64)
        self.half = np.zeros((0, 3))
        self.radius = np.zeros(0)
        self.mass = np.zeros(0)
        self.inertia = np.zeros((0, 3))  # principal moments in the body frame
        self.mu = np.zeros(0)
        self.free = np.zeros(0, bool)  # False: kinematic
        self.position = np.zeros((0, 3))
        self.quaternion = np.zeros((0, 4))  # (w, x, y, z)
        self.velocity = np.zeros((0, 6))
        self.bound = np.zeros(0)  # bounding-sphere radius
        self.target: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # kinematic targets

    def __len__(self) -> int:
        return len(self.mass)

    def add(self, shape, half, radius, mass, inertia, mu, free, position, quaternion) -> int:
        def cat(a, row):
            return np.concatenate([a, np.asarray([row], dtype=a.dtype)])

        self.shape = cat(self.shape, shape)
        self.half, self.radius = cat(self.half, half), cat(self.radius, radius)
        self.mass, self.inertia = cat(self.mass, mass), cat(self.inertia, inertia)
        self.mu, self.free = cat(self.mu, mu), cat(self.free, free)
        self.position = cat(self.position, position)
        self.quaternion = cat(self.quaternion, quaternion)
        self.velocity = cat(self.velocity, np.zeros(6))
        self.bound = np.where(self.shape == ct.BOX, np.linalg.norm(self.half, axis=1), self.radius)
        return len(self) - 1


def _object_body(o: RigidObject) -> tuple:
    if isinstance(o, Box):
        h = o.half_size
        moments = [h[1] ** 2 + h[2] ** 2, h[0] ** 2 + h[2] ** 2, h[0] ** 2 + h[1] ** 2]
        return ct.BOX, h, 0.0, o.mass, o.mass / 3 * np.array(moments)
    return ct.SPHERE, np.zeros(3), o.radius, o.mass, np.full(3, 0.4 * o.mass * o.radius**2)


_NO_ROTATIONS = np.zeros((3, 3, 0))


def link_runs(links: np.ndarray, built: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The links ``built`` (indices into ``links``) in the solver's order, sorted by parent
    minus child and then by child, and their runs: (R, 4) uint64 rows (first link, count,
    first child, first parent) of links whose children and parents are both consecutive."""
    a, b = links[built, 0].astype(np.int64), links[built, 1].astype(np.int64)
    order = np.lexsort((a, b - a))
    built, a, b = built[order], a[order], b[order]
    if not len(built):
        return built, np.zeros((0, 4), np.uint64)
    step = (np.diff(a) != 1) | (np.diff(b) != 1)
    starts = np.concatenate([[0], np.flatnonzero(step) + 1])
    counts = np.diff(np.concatenate([starts, [len(built)]]))
    runs = np.stack([starts, counts, a[starts], b[starts]], axis=1).astype(np.uint64)
    return built, runs


class MsdSimulation:
    """A Scene stepped by springmesh's implicit solver. State is numpy arrays in topology order."""

    engine = "msd"

    def __init__(self, scene: Scene, options: Options | None = None) -> None:
        self.scene = scene
        self.options = options or Options()
        top, mat = scene.topology, scene.material
        h = scene.dt
        n = top.n_nodes
        self._steps = 0
        self.diagnostics = Diagnostics(node_radius=scene.material.radius(scene.topology))
        self._x = top.positions.astype(np.float64).copy()
        self._v = np.zeros((n, 3))
        self._pinned = scene.fixed.copy()
        self._pin_velocity = np.zeros((n, 3))  # a dragged pin's velocity over the next step
        self._external = np.zeros((n, 3))
        self._node_mass = np.full(n, float(mat.node_mass))
        self._node_drag = h * mat.linear_drag * self._node_mass
        weight = np.array([0.0, 0.0, -scene.gravity * mat.node_mass])
        self._node_weight = np.tile(weight if mat.node_gravity else np.zeros(3), (n, 1))
        self._radius = float(mat.radius(top))
        self._collider = np.ones(n, bool) if mat.colliders == "all" else top.layer == 0
        # Surface contact: the colliding layers' triangles, those of torn links left out.
        self._triangles = np.zeros((0, 3), np.int64)
        if self.options.surface_contact:
            tri = top.triangles.astype(np.int64)
            self._triangles = np.ascontiguousarray(tri[self._collider[tri].all(axis=1)])

        # Links. Those between two fixed nodes can never act: left out.
        fixed = scene.fixed
        keep = np.flatnonzero(~(fixed[top.links[:, 0]] & fixed[top.links[:, 1]]))
        keep, runs = link_runs(top.links, keep)  # the solver's order: runs of links
        la = np.ascontiguousarray(top.links[keep, 0], dtype=np.int64)
        lb = np.ascontiguousarray(top.links[keep, 1], dtype=np.int64)
        k, c = (np.ascontiguousarray(v[keep]) for v in mat.link_coefficients(top))
        m = len(la)
        none_i, none3 = np.zeros(0, np.int64), np.zeros((3, 0))
        no_runs = np.zeros((0, 4), np.uint64)
        self._rotating = mat.joint == "configurable" and not mat.freeze_rotation
        n_rot = n if self._rotating else 0
        self._n_rot = n_rot
        self._q = np.tile([1.0, 0.0, 0.0, 0.0], (n_rot, 1))  # node orientations
        self._w = np.zeros((n_rot, 3))  # node angular velocities (world)
        inertia = np.full(n_rot, 0.4 * mat.node_mass * self._radius**2)
        self._node_inertia = inertia
        self._node_angular_drag = h * mat.angular_drag * inertia
        if mat.joint == "configurable":
            ks, cs = mat.angular_coefficients(top)
            limit = top.spacing if mat.linear_limit is None else mat.linear_limit
            d0 = np.ascontiguousarray((top.positions[la] - top.positions[lb]).T)  # a from b
            self._joints = (
                la, lb, d0, k, c, np.full(m, ks), np.full(m, cs), np.full(m, float(limit)),
                mat.limit_factor * k, mat.limit_factor * c, np.zeros((3, m)), runs,
            )  # fmt: skip
            self._springs = (none_i, none_i, np.zeros((3, 0)), *(np.zeros(0),) * 4, no_runs)
        else:
            if mat.spring_model == "axial":
                offset = np.zeros((m, 3))
                lo = np.ascontiguousarray(top.rest_length[keep], dtype=float)
                hi = lo.copy()
            else:
                offset = links.link_vectors(top.links, top.positions)[keep]
                lo_hi = links.spring_range(mat)
                lo, hi = np.full(m, lo_hi[0]), np.full(m, lo_hi[1])
            self._springs = (la, lb, np.ascontiguousarray(offset.T), lo, hi, k, c, runs)
            z = np.zeros(0)
            self._joints = (none_i, none_i, none3, z, z, z, z, z, z, z, none3, no_runs)
        self._n_springs, self._n_joints = len(self._springs[0]), len(self._joints[0])
        # Strain-dependent links and tearing: the base coefficients of the links built, and
        # which of the topology's links have broken.
        self._link_index = keep
        self._k0, self._c0 = k.copy(), c.copy()
        self._broken = np.zeros(top.n_links, bool)

        self._bodies = _Bodies()
        self._object_body: list[int] = []  # body index of each object
        self._pad_body: list[int] = []  # body index of each kinematic box
        self._added: list[RigidObject] = []
        for i, o in enumerate(scene.objects):
            self._add_body(o, scene.object_position(i))
        self._ground = scene.ground
        # Contacts of the last step (friction's memory, and the reports).
        self._contact_keys = np.zeros(0, np.int64)
        self._contact_slip = np.zeros((0, 3))
        self._contact_lambda = np.zeros(0)
        self._contact_force = np.zeros((0, 3))
        self._contact_index = np.zeros((0, 3), np.int64)
        self._contact_triangle = np.zeros((0, 3), np.int64)
        self._state_cache: State | None = None
        self._stats = np.zeros(4)
        self._last_change: np.ndarray | None = None  # u - u0 of the last step
        self._layout_cache: tuple | None = None  # see _layout
        self._last_turn: np.ndarray | None = None  # each body's rotation vector, last step
        self._node_force = self._node_weight.copy()  # weight + external forces
        # Per-step work arrays (their sizes change only with the contacts).
        ns, nj = self._n_springs, self._n_joints
        self._work_links = (
            np.zeros((3, ns)), np.zeros(ns), np.zeros((6, ns)), np.zeros((3, nj)),
            np.zeros((6, nj)), np.zeros(nj), np.zeros((6, n)), np.zeros((n_rot, 6)),
        )  # fmt: skip
        # scratch of the link passes: a force per link, and per joint two more where nodes turn
        nt = nj if n_rot else 0
        self._link_w = (np.zeros((3, max(ns, nj))), np.zeros((3, nt)), np.zeros((3, nt)))
        self._diag_x = np.zeros((n_rot, 3, 3))

    # -- building ----------------------------------------------------------------------------
    def _add_body(self, o: RigidObject, position: np.ndarray) -> int:
        shape, half, radius, mass, inertia = _object_body(o)
        b = self._bodies.add(
            shape, half, radius, mass, inertia, o.friction, True, position, o.quaternion
        )
        self._object_body.append(b)
        return b

    # -- running -----------------------------------------------------------------------------
    @property
    def objects(self) -> tuple[RigidObject, ...]:
        return (*self.scene.objects, *self._added)

    @property
    def time(self) -> float:
        return self._steps * self.scene.dt

    def step(self, n: int = 1) -> None:
        for _ in range(int(n)):
            self._step_once()
        self._state_cache = None

    def _step_once(self) -> None:
        h = self.scene.dt
        opts = self.options
        n, n_rot, bodies = len(self._x), self._n_rot, self._bodies
        nb = len(bodies)
        R = np.empty((nb, 3, 3))
        sv.quat_matrices(bodies.quaternion, R)
        # Kinematic velocities over this step: the pads' targets (else they hold still).
        bodies.velocity[~bodies.free] = 0.0
        for b, (p, q) in bodies.target.items():
            bodies.velocity[b, :3] = (p - bodies.position[b]) / h
            turn = (
                Rotation.from_quat(q, scalar_first=True)
                * Rotation.from_quat(bodies.quaternion[b], scalar_first=True).inv()
            )
            bodies.velocity[b, 3:] = turn.as_rotvec() / h
        if self.scene.material.strain_dependent:
            self._update_coefficients()
        ci, cf, c_tri, c_bary = self._find_contacts(R)
        normal = np.ascontiguousarray(cf[:, 6:9])
        slip, lam = np.zeros((len(ci), 3)), np.zeros(len(ci))
        order = np.argsort(self._contact_keys, kind="stable")
        turn = self._last_turn if self._last_turn is not None else np.zeros((nb, 3))
        ct.carry_contacts(
            ci[:, 3], normal, self._contact_keys[order], self._contact_slip[order],
            self._contact_lambda[order], self._contact_index[order, 2], turn, slip, lam,
        )  # fmt: skip
        # With contact_penetration a node's contact stiffens with its load: the last step's
        # normal force over that fraction of the node radius, so that a heavy load does not
        # sink into the spheres while a light one keeps a soft contact, which Newton converges
        # on fast; between contact_stiffness and LOAD_STIFFENING times it (without the cap, a
        # pad that closes to a fixed width would raise the force and the stiffness for ever).
        if opts.contact_penetration is not None:
            on_mesh = ci[:, 0] != sv.WORLD  # side A a node or a surface triangle, not a body
            base = cf[on_mesh, 10]
            load = lam[on_mesh] / (opts.contact_penetration * self._radius)
            cf[on_mesh, 10] = np.clip(load, base, LOAD_STIFFENING * base)
        contacts = (
            np.ascontiguousarray(ci[:, 0]), np.ascontiguousarray(ci[:, 1]),
            np.ascontiguousarray(cf[:, 0:3]), np.ascontiguousarray(ci[:, 2]),
            np.ascontiguousarray(cf[:, 3:6]), normal, np.ascontiguousarray(cf[:, 9]),
            np.ascontiguousarray(cf[:, 10]), np.ascontiguousarray(cf[:, 11]), slip, lam,
            c_tri, c_bary,
        )  # fmt: skip

        # Node rotations at the start of the step, and each joint's relative rotation.
        if n_rot:
            Rn = np.empty((n_rot, 3, 3))
            sv.quat_matrices(self._q, Rn)
            sv.relative_rotations(self._q, self._joints[0], self._joints[1], Rn, self._joints[10])
            Rn = np.ascontiguousarray(Rn.transpose(1, 2, 0))  # component-major, as the kernels
        else:
            Rn = _NO_ROTATIONS
        nodes = (
            h, n_rot, self._node_mass, self._node_drag, self._node_inertia,
            self._node_angular_drag, np.ascontiguousarray(self._x.T),
            np.ascontiguousarray(self._node_force.T), Rn,
        )  # fmt: skip
        body_mass = np.zeros((nb, 6, 6))
        for b in range(nb):
            body_mass[b, :3, :3] = bodies.mass[b] * np.eye(3)
            body_mass[b, 3:, 3:] = (R[b] * bodies.inertia[b]) @ R[b].T
        body_force = np.zeros((nb, 6))
        body_force[:, 2] = -self.scene.gravity * bodies.mass

        # Unknowns: node velocities, node angular velocities, body velocities.
        free, inv_mass, pinned_dofs, pinned_rot_dofs = self._layout()
        u0 = np.concatenate([self._v.T.ravel(), self._w.T.ravel(), bodies.velocity.ravel()])
        u0[pinned_dofs] = self._pin_velocity.T.ravel()[pinned_dofs]
        u0[pinned_rot_dofs] = 0.0
        u = u0.copy()
        last = self._last_change
        if last is not None and len(last) == len(u):
            # The first guess: the last step's velocity change again (the motion is smooth
            # where it is damped; a guess never changes the answer, only the work).
            u += np.where(free, last, 0.0)
        contact_f = np.zeros((len(ci), 3))
        work = (
            *self._work_links, np.zeros((len(ci), 6)), contact_f, self._link_w, self._diag_x
        )  # fmt: skip
        stats = self._stats
        settings = (
            float(opts.tolerance), float(opts.rtol), int(opts.max_newton), int(opts.max_cg),
            int(stats[0]),  # the last step's Newton iterations (solve_step's first forcing)
        )  # fmt: skip
        sv.solve_step(
            u, u0, free, inv_mass, nodes, self._springs, self._joints, (body_mass, body_force),
            contacts, work, settings, stats,
        )  # fmt: skip
        deepest = ct.finish_contacts(u, n, h, 3 * n + 3 * n_rot, 3 * n if n_rot else -1, contacts)
        d = self.diagnostics
        d.steps += 1
        d.newton_iterations += int(stats[0])
        d.cg_iterations += int(stats[1])
        d.unconverged_steps += int(stats[2] == 0.0)
        d.worst_residual = max(d.worst_residual, float(stats[3]))
        d.max_penetration = max(d.max_penetration, float(deepest))
        d.contacts = len(ci)
        self._contact_keys, self._contact_slip, self._contact_lambda = ci[:, 3].copy(), slip, lam
        self._contact_force, self._contact_index = contact_f, ci[:, :3].copy()
        self._contact_triangle = c_tri

        # Advance.
        self._last_change = u - u0
        self._v = u[: 3 * n].reshape(3, n).T.copy()
        self._x = self._x + h * self._v
        self._pin_velocity[:] = 0.0
        if n_rot:
            self._w = u[3 * n : 3 * n + 3 * n_rot].reshape(3, n_rot).T.copy()
            sv.integrate_rotations(self._q, self._w, h)
        if nb:
            bodies.velocity = u[3 * n + 3 * n_rot :].reshape(-1, 6).copy()
            self._last_turn = h * bodies.velocity[:, 3:]
            bodies.position = bodies.position + h * bodies.velocity[:, :3]
            sv.integrate_rotations(
                bodies.quaternion, np.ascontiguousarray(bodies.velocity[:, 3:]), h
            )
            for b, (p, q) in bodies.target.items():
                bodies.position[b], bodies.quaternion[b] = p, q
            bodies.target = {}
        self._steps += 1
        if self.scene.material.tears:
            self._tear()

    # -- strain-dependent links and tearing ----------------------------------------------------
    def _quaternions(self) -> np.ndarray | None:
        return self._q if self._n_rot else None

    def _set_coefficients(self, k: np.ndarray, c: np.ndarray) -> None:
        """Every link's k and c (the links built, in their order), in place: the kernels read
        the same arrays."""
        mat = self.scene.material
        if self._n_joints:
            j = self._joints
            j[3][:], j[4][:] = k, c
            j[8][:], j[9][:] = mat.limit_factor * k, mat.limit_factor * c
        else:
            self._springs[5][:], self._springs[6][:] = k, c

    def _update_coefficients(self) -> None:
        """k = k0 + (strain alpha)^2, c = c0 + (strain beta)^2 at the start of the step."""
        top, mat = self.scene.topology, self.scene.material
        strain = links.link_strain(top, mat, self._x, self._quaternions())[self._link_index]
        k, c = links.strain_coefficients(self._k0, self._c0, strain, mat)
        alive = ~self._broken[self._link_index]
        self._set_coefficients(k * alive, c * alive)

    def _tear(self) -> None:
        """Break, for good, the links that passed the material's strain or force."""
        top, mat = self.scene.topology, self.scene.material
        now = links.torn(top, mat, self._x, self._quaternions()) & ~self._broken
        now[np.setdiff1d(np.arange(top.n_links), self._link_index)] = False
        if not now.any():
            return
        self._broken |= now
        alive = ~self._broken[self._link_index]
        j, sp = self._joints, self._springs
        if self._n_joints:
            for a in (j[3], j[4], j[5], j[6], j[8], j[9]):
                a *= alive
        else:
            sp[5][:] *= alive
            sp[6][:] *= alive
        self._k0, self._c0 = self._k0 * alive, self._c0 * alive
        if len(self._triangles):  # the surface opens where a link tore
            keep = measure.intact_triangles(self._triangles, top.links, self._broken)
            self._triangles = np.ascontiguousarray(self._triangles[keep])

    def broken_links(self) -> np.ndarray:
        """(M,) bool in topology link order: the links broken so far."""
        return self._broken.copy()

    def _layout(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Which unknowns are free, their inverse masses (the fallback descent's scale), and
        the pinned nodes' unknowns; kept until a pin or a body changes them."""
        if self._layout_cache is None:
            n, n_rot, b = len(self._x), self._n_rot, self._bodies
            free = np.concatenate(
                [np.tile(~self._pinned, 3), np.tile(~self._pinned[:n_rot], 3),
                 np.repeat(b.free, 6)]
            )  # fmt: skip
            moments = b.inertia.min(axis=1) if len(b) else np.zeros(0)
            inv_mass = np.concatenate(
                [np.tile(1.0 / self._node_mass, 3), np.tile(1.0 / self._node_inertia, 3),
                 (1.0 / np.stack([b.mass] * 3 + [moments] * 3, axis=1)).ravel()]
            )  # fmt: skip
            pinned = np.flatnonzero(self._pinned)
            dofs = (n * np.arange(3)[:, None] + pinned).ravel()  # component-major
            rot = 3 * n + dofs if n_rot else np.zeros(0, np.int64)
            self._layout_cache = (free, inv_mass, dofs, rot)
        return self._layout_cache

    def _find_contacts(self, R: np.ndarray) -> tuple[np.ndarray, ...]:
        """The step's contacts: (C, 4) indices and keys, (C, 12) geometry, and each surface
        contact's triangle (C, 3) and barycentric weights (C, 3)."""
        b = self._bodies
        g = self._ground
        dt, mu, r = self.scene.dt, float(self.scene.material.friction), self._radius
        stiffness = self.options.contact_stiffness
        cap = max(64, 2 * len(self._contact_keys))
        while True:
            out_i = np.zeros((cap, 4), np.int64)
            out_f = np.zeros((cap, 12))
            out_t = np.zeros((cap, 3), np.int64)
            out_w = np.zeros((cap, 3))
            count = ct.find_contacts(
                dt, self._x, self._v, self._collider, ~self._pinned, r, self._node_mass, mu,
                b.shape, R, b.position, b.velocity, b.half, b.radius, b.bound, b.mass,
                b.free, b.mu, g is not None, g.height if g else 0.0, g.friction if g else 0.0,
                stiffness, out_i, out_f, cap,
            )  # fmt: skip
            if len(self._triangles) and len(b):
                count = ct.find_surface_contacts(
                    dt, self._x, self._v, self._triangles, ~self._pinned, r, self._node_mass,
                    mu, b.shape, R, b.position, b.velocity, b.half, b.radius, b.bound,
                    b.mass, b.free, b.mu, stiffness, out_i, out_f, out_t, out_w, count, cap,
                )  # fmt: skip
            if count <= cap:
                return out_i[:count], out_f[:count], out_t[:count], out_w[:count]
            cap = count

    def set_node_forces(self, forces: np.ndarray | None) -> None:
        """External forces (N, 3) [N] on the nodes at every step until changed; None: none."""
        if forces is None:
            self._external = np.zeros_like(self._x)
            self._node_force = self._node_weight.copy()
            return
        f = check_node_forces(forces, len(self._x))
        self._external = f
        self._node_force = self._node_weight + f

    def node_forces(self) -> np.ndarray:
        return self._external.copy()

    def state(self) -> State:
        if self._state_cache is None:
            b = self._bodies
            objs = self._object_body
            self._state_cache = State(
                time=self.time,
                node_positions=self._x,
                node_velocities=self._v,
                node_pinned=self._pinned,
                object_poses=np.concatenate([b.position[objs], b.quaternion[objs]], axis=1)
                if objs
                else np.zeros((0, 7)),
                object_velocities=b.velocity[objs] if objs else np.zeros((0, 6)),
            )
        return self._state_cache

    def _body_contact_forces(self, bodies: list[int]) -> np.ndarray:
        """(len(bodies), 3) net contact force on each of ``bodies`` over the last step."""
        out = np.zeros((len(bodies), 3))
        if not bodies or not len(self._contact_force):
            return out
        where = np.full(len(self._bodies), -1)
        where[bodies] = np.arange(len(bodies))
        a, bb = self._contact_index[:, 1], self._contact_index[:, 2]
        f = self._contact_force  # on side A
        on_a = (a >= 0) & (where[np.maximum(a, 0)] >= 0)
        np.add.at(out, where[a[on_a]], f[on_a])
        on_b = (bb >= 0) & (where[np.maximum(bb, 0)] >= 0)
        np.add.at(out, where[bb[on_b]], -f[on_b])
        return out

    def contact_forces(self) -> np.ndarray:
        """(K, 3) net contact force on each object during the last step [N]."""
        return self._body_contact_forces(self._object_body)

    # -- capabilities: run-time edits and kinematic bodies -------------------------------------
    def add_object(
        self, obj: RigidObject, position: tuple[float, float, float] | None = None
    ) -> int:
        """Drop a new rigid object into the running simulation (at ``position``, or placed
        above the mesh and the objects as they are now); ``scene`` stays as it was built."""
        at = drop_position(self, obj, position)
        if obj.bounciness > 0:
            raise ParameterError("bounciness", obj.bounciness, "must be 0 in msd (inelastic)")
        self._added.append(obj)
        self._add_body(obj, at)
        self._state_cache = self._layout_cache = None
        return len(self._object_body) - 1

    def set_node_pinned(self, index: int, pinned: bool) -> None:
        """Pin a node where it is (it holds still), or release it."""
        check_pin_edit(self, index, bool(pinned))
        self._pinned = self._pinned.copy()
        self._pinned[index] = bool(pinned)
        self._v[index] = 0.0
        self._state_cache = self._layout_cache = None

    def move_pinned_node(
        self, index: int, position: np.ndarray | tuple[float, float, float]
    ) -> None:
        """Drag a pinned node: it reaches ``position`` over the next step."""
        check_pin_edit(self, index)
        p = check_point("position", position)
        self._pin_velocity[index] = (p - self._x[index]) / self.scene.dt

    def add_kinematic_box(
        self,
        half_size: np.ndarray | tuple[float, float, float],
        position: np.ndarray | tuple[float, float, float],
        quaternion: np.ndarray | tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
        friction: float = 1.0,
        name: str = "pad",
    ) -> int:
        """A kinematic box (a gripper pad) that touches nodes and objects; returns its index."""
        h = check_pad(half_size, friction)
        at, q = check_point("position", position), check_quaternion(quaternion)
        b = self._bodies.add(ct.BOX, h, 0.0, 1.0, np.ones(3), friction, False, at, q)
        self._pad_body.append(b)
        self._layout_cache = None
        return len(self._pad_body) - 1

    def set_kinematic_target(
        self,
        index: int,
        position: np.ndarray | tuple[float, float, float],
        quaternion: np.ndarray | tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
    ) -> None:
        """Where kinematic box ``index`` will be after the next step (it moves there with the
        implied velocity, so contacts see a moving pad, not a teleport)."""
        check_index("kinematic box", index, len(self._pad_body))
        target = (check_point("position", position), check_quaternion(quaternion))
        self._bodies.target[self._pad_body[index]] = target

    def kinematic_poses(self) -> np.ndarray:
        """(P, 7) poses of the kinematic boxes: position then quaternion (w, x, y, z)."""
        b, pads = self._bodies, self._pad_body
        if not pads:
            return np.zeros((0, 7))
        return np.concatenate([b.position[pads], b.quaternion[pads]], axis=1)

    def kinematic_contact_forces(self) -> tuple[np.ndarray, list[set[int]]]:
        """(P, 3) contact force on each kinematic box over the last step [N], and the nodes
        each one touched (pushing on it) in that step."""
        forces = self._body_contact_forces(self._pad_body)
        touched: list[set[int]] = [set() for _ in self._pad_body]
        if len(self._contact_force):
            pushing = np.abs(self._contact_force).sum(axis=1) > 0
            node, tri = self._contact_index[:, 0], self._contact_triangle
            for p, body in enumerate(self._pad_body):
                mine = pushing & (self._contact_index[:, 2] == body)
                touched[p] = set(node[mine & (node >= 0)].tolist())
                touched[p].update(tri[mine & (node == sv.TRIANGLE)].ravel().tolist())
        return forces, touched
