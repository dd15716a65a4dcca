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
from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from springmesh import links, measure
from springmesh.engines.msd import Options
from springmesh.engines.msd import contacts as ct
from springmesh.engines.msd import solver as sv
from springmesh.engines.msd import step as kernel
from springmesh.engines.protocol import (
    State,
    check_node_forces,
    check_pad,
    check_path,
    check_pin_edit,
    check_point,
    check_quaternion,
    drop_position,
    unturned,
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
        # kinematic targets: where a kinematic body is after the next step
        self.target_on = np.zeros(0, bool)
        self.target_position = np.zeros((0, 3))
        self.target_quaternion = np.zeros((0, 4))
        self.last_turn = np.zeros((0, 3))  # each body's rotation vector over the last step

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
        self.target_on = cat(self.target_on, False)
        self.target_position = cat(self.target_position, position)
        self.target_quaternion = cat(self.target_quaternion, quaternion)
        self.last_turn = cat(self.last_turn, np.zeros(3))
        return len(self) - 1

    def arrays(self) -> kernel.Bodies:
        return kernel.Bodies(*(getattr(self, f) for f in kernel.Bodies._fields))


def _object_body(o: RigidObject) -> tuple:
    if isinstance(o, Box):
        return ct.BOX, o.half_size, 0.0, o.mass, links.box_inertia(o.mass, o.half_size)
    return (
        ct.SPHERE,
        np.zeros(3),
        o.radius,
        o.mass,
        np.full(3, links.sphere_inertia(o.mass, o.radius)),
    )


# A run's loop has a fixed cost (about 20 loops to set up, a few ns each); a link with
# nothing in it costs one pass of a vector loop. Gaps in a run of up to this many links are
# filled with empty links (k = c = 0) rather than starting a new run (docs/msd.md, "How the
# kernels are laid out": a 5x5-cell grid's 19 runs become 4).
MAX_FILL = 8


def link_runs(
    links: np.ndarray, built: np.ndarray, fill: int = MAX_FILL
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The links ``built`` (indices into ``links``) in the solver's order, sorted by parent
    minus child and then by child, gaps of up to ``fill`` missing children filled with empty
    links, and their runs.

    Returns (slots, a, b, runs): each slot's link (-1: an empty link), its child and parent,
    and (R, 4) uint64 rows (first slot, count, first child, first parent) of slots whose
    children and parents are both consecutive. An empty link joins nodes between two of the
    same run's, so it never reaches past the mesh."""
    a, b = links[built, 0].astype(np.int64), links[built, 1].astype(np.int64)
    order = np.lexsort((a, b - a))
    built, a, b = built[order], a[order], b[order]
    if not len(built):
        return built, a, b, np.zeros((0, 4), np.uint64)
    gap = np.diff(a) - 1  # children missing between neighbours of one direction
    filled = np.zeros(len(a), np.int64)
    filled[:-1] = np.where((np.diff(b - a) == 0) & (gap >= 1) & (gap <= fill), gap, 0)
    size = 1 + filled
    src = np.repeat(np.arange(len(a)), size)  # the link each slot follows
    k = np.arange(len(src)) - np.repeat(np.cumsum(size) - size, size)  # 0: the link itself
    slots = np.where(k == 0, built[src], -1)
    a, b = a[src] + k, b[src] + k
    step = (np.diff(a) != 1) | (np.diff(b) != 1)
    starts = np.concatenate([[0], np.flatnonzero(step) + 1])
    counts = np.diff(np.concatenate([starts, [len(slots)]]))
    runs = np.stack([starts, counts, a[starts], b[starts]], axis=1).astype(np.uint64)
    return slots, a, b, runs


class MsdSimulation:
    """A Scene stepped by springmesh's implicit solver. State is numpy arrays in topology order;
    ``step(n)`` makes all n steps in one compiled call (step.py)."""

    engine = "msd"

    def __init__(self, scene: Scene, options: Options | None = None) -> None:
        self.scene = scene
        self.options = options or Options()
        opts = self.options
        top, mat = scene.topology, scene.material
        h = scene.dt
        n = top.n_nodes
        self.diagnostics = Diagnostics(node_radius=scene.material.radius(scene.topology))
        self._radius = float(mat.radius(top))
        n_rot = n if mat.joint == "configurable" and not mat.freeze_rotation else 0
        self._n_rot = n_rot
        node_mass = np.full(n, float(mat.node_mass))
        inertia = np.full(n_rot, links.node_inertia(mat, top))
        weight = np.array([0.0, 0.0, -scene.gravity * mat.node_mass])
        self._node_weight = np.tile(weight if mat.node_gravity else np.zeros(3), (n, 1))
        self._external = np.zeros((n, 3))
        self._nodes = kernel.Nodes(
            x=top.positions.astype(np.float64).copy(),
            v=np.zeros((n, 3)),
            q=np.tile([1.0, 0.0, 0.0, 0.0], (n_rot, 1)),  # node orientations
            w=np.zeros((n_rot, 3)),  # node angular velocities (world)
            pinned=scene.fixed.copy(),
            node_free=~scene.fixed,
            pin_velocity=np.zeros((n, 3)),  # a dragged pin's velocity over the next step
            force=self._node_weight.copy(),  # weight + external forces
            broken=np.zeros(top.n_links, bool),  # topology order
        )
        collider = np.ones(n, bool) if mat.colliders == "all" else top.layer == 0
        # Surface contact: the colliding layers' triangles, those of torn links left out.
        self._triangles = np.zeros((0, 3), np.int64)
        if opts.surface_contact:
            tri = top.triangles.astype(np.int64)
            self._triangles = np.ascontiguousarray(tri[collider[tri].all(axis=1)])

        # Links. Those between two fixed nodes can never act: left out.
        fixed = scene.fixed
        keep = np.flatnonzero(~(fixed[top.links[:, 0]] & fixed[top.links[:, 1]]))
        keep, la, lb, runs = link_runs(top.links, keep)  # the solver's order: runs of links
        model = links.model(top, mat)  # every coefficient, resolved once
        real = keep >= 0

        def pick(v: np.ndarray) -> np.ndarray:
            """Per slot: the link's value, 0 for an empty link (no force, no stiffness)."""
            out = np.zeros((len(keep), *v.shape[1:]))
            out[real] = v[keep[real]]
            return out

        k, c = pick(model.k), pick(model.c)
        m = len(la)
        none_i, none3 = np.zeros(0, np.int64), np.zeros((3, 0))
        no_runs = np.zeros((0, 4), np.uint64)
        z = np.zeros(0)
        if isinstance(model, links.ConfigurableJoint):
            d0 = np.ascontiguousarray(-pick(model.d0).T)  # a from b at the start
            kl, cl = pick(model.kl), pick(model.cl)
            joints = kernel.Joints(
                la, lb, d0, k.copy(), c.copy(), real * float(model.ks), real * float(model.cs),
                np.full(m, model.limit), kl, cl, np.zeros((3, m)), runs,
            )  # fmt: skip
            springs = kernel.Springs(none_i, none_i, np.zeros((3, 0)), z, z, z, z, no_runs)
            law = kernel.CONFIGURABLE
        else:
            law = kernel.AXIAL if model.name == "axial" else kernel.UNITY
            offset, lo, hi = pick(model.offset), pick(model.lo), pick(model.hi)
            springs = kernel.Springs(
                la, lb, np.ascontiguousarray(offset.T), lo, hi, k.copy(), c.copy(), runs
            )
            joints = kernel.Joints(none_i, none_i, none3, z, z, z, z, z, z, z, none3, no_runs)
        ns, nj = len(springs[0]), len(joints[0])
        inf = np.inf
        g = scene.ground
        self._model = kernel.Model(
            h=float(h), gravity=float(scene.gravity), n_rot=n_rot, node_mass=node_mass,
            node_drag=h * mat.linear_drag * node_mass, node_inertia=inertia,
            node_angular_drag=h * mat.angular_drag * inertia, radius=self._radius,
            node_mu=float(mat.friction), collider=collider, springs=springs, joints=joints,
            law=law, rest=pick(top.rest_length),
            k0=k.copy(), c0=c.copy(), alpha=float(mat.strain_stiffening),
            beta=float(mat.strain_damping),
            break_strain=inf if mat.break_strain is None else float(mat.break_strain),
            break_force=inf if mat.break_force is None else float(mat.break_force),
            limit_factor=float(mat.limit_factor), link_index=keep.astype(np.int64),
            ground=g is not None, ground_z=float(g.height) if g else 0.0,
            ground_mu=float(g.friction) if g else 0.0,
            stiffness=float(opts.contact_stiffness),
            penetration=-1.0 if opts.contact_penetration is None else opts.contact_penetration,
            load_stiffening=LOAD_STIFFENING, tol=float(opts.tolerance), rtol=float(opts.rtol),
            max_newton=int(opts.max_newton), max_cg=int(opts.max_cg),
        )  # fmt: skip

        self._bodies = _Bodies()
        self._object_body: list[int] = []  # body index of each object
        self._pad_body: list[int] = []  # body index of each kinematic box
        self._added: list[RigidObject] = []
        for i, o in enumerate(scene.objects):
            self._add_body(o, scene.object_position(i))
        self._memory = kernel.memory(64)  # the contacts (grown when a step needs more)
        self._counters = np.zeros(kernel.N_COUNTERS, np.int64)
        self._stats = np.zeros(4)  # the solver's last step
        self._totals = np.zeros(kernel.N_TOTALS)
        self._state_cache: State | None = None
        self._layout_cache: kernel.Layout | None = None  # see _layout
        self._last_change = np.zeros(0)  # u - u0 of the last step
        # Per-step work arrays of the link passes (their sizes are the mesh's).
        nt = nj if n_rot else 0
        self._work = kernel.Work(
            damp_n=np.zeros((3, ns)),
            damp_c=np.zeros(ns),
            spring_h=np.zeros((6, ns)),
            rho=np.zeros((3, nj)),
            joint_h=np.zeros((6, nj)),
            joint_ht=np.zeros(nj),
            diag=np.zeros((6, n)),
            diag_r=np.zeros((n_rot, 6)),
            diag_x=np.zeros((n_rot, 3, 3)),
            # a force per link, and per joint two more where nodes turn
            link_scratch=(np.zeros((3, max(ns, nj))), np.zeros((3, nt)), np.zeros((3, nt))),
            energy=np.zeros(max(n, ns, nj)),  # one per node or link, summed in a fixed order
            acts=np.zeros(ns),  # each spring acting (1) or in its dead band (0) at its block
            limit_acts=np.zeros(nj),  # each joint's axes beyond its soft limit there, as bits
            switched=np.zeros(1),  # how many links' laws switched since (solver.evaluate)
        )
        self._args: tuple | None = None  # the kernel's arguments (see _kernel_args)
        self._entry: Callable[..., int] | None = None  # advance, compiled for self._args

    # -- building ----------------------------------------------------------------------------
    def _add_body(self, o: RigidObject, position: np.ndarray) -> int:
        shape, half, radius, mass, inertia = _object_body(o)
        b = self._bodies.add(
            shape, half, radius, mass, inertia, o.friction, True, position, o.quaternion
        )
        self._object_body.append(b)
        self._args = self._layout_cache = None
        return b

    def _kernel_args(self) -> tuple:
        """What step.advance takes, kept until an edit changes an array's size (the step's
        work arrays, step.Buffers, are made anew then: their sizes are the nodes', the
        bodies' and the contacts' capacity)."""
        if self._args is None:
            self._entry = None
            buf = kernel.buffers(
                len(self._nodes.x), self._n_rot, len(self._bodies), len(self._memory.keys)
            )
            self._args = (
                self._model, self._nodes, self._bodies.arrays(), self._layout(), self._memory,
                self._counters, self._work, self._stats, self._totals, buf,
            )  # fmt: skip
        return self._args

    # -- running -----------------------------------------------------------------------------
    @property
    def objects(self) -> tuple[RigidObject, ...]:
        return (*self.scene.objects, *self._added)

    @property
    def time(self) -> float:
        return int(self._totals[kernel.STEPS]) * self.scene.dt

    def step(self, n: int = 1) -> None:
        self._advance(int(n), kernel.NO_SCHEDULE)

    def step_kinematic(self, positions: np.ndarray, quaternions: np.ndarray) -> None:
        """len(positions) steps in one compiled call, kinematic box p at positions[s, p]
        (S, P, 3) and quaternions[s, p] (S, P, 4) after step s (KinematicPaths)."""
        pads = self._pad_body
        p, q = check_path(positions, quaternions, len(pads))
        n_bodies = len(self._bodies.mass)
        on = np.zeros((len(p), n_bodies), bool)
        at, turn = np.zeros((len(p), n_bodies, 3)), np.zeros((len(p), n_bodies, 4))
        on[:, pads], at[:, pads], turn[:, pads] = True, p, q
        self._advance(len(p), kernel.schedule(on, at, turn))

    def _advance(self, n: int, plan: kernel.Schedule) -> None:
        left = n
        c = self._counters
        while left > 0:
            done = n - left
            rest = kernel.Schedule(plan.on[done:], plan.position[done:], plan.quaternion[done:])
            args = self._kernel_args()
            if self._entry is None:  # the dispatcher compiles or loads it, then its entry
                left -= kernel.advance(left, rest, *args)
                self._entry = kernel.entry(args) or kernel.advance
            else:
                left -= self._entry(left, rest, *args)
            if c[kernel.NEEDED]:
                self._grow_memory(int(c[kernel.NEEDED]))
            if c[kernel.TORE]:
                self._open_surface()
        self._state_cache = None
        t, d = self._totals, self.diagnostics
        d.steps, d.newton_iterations = int(t[kernel.STEPS]), int(t[kernel.NEWTON])
        d.cg_iterations, d.unconverged_steps = int(t[kernel.CG]), int(t[kernel.UNCONVERGED])
        d.worst_residual, d.max_penetration = float(t[kernel.WORST]), float(t[kernel.DEEPEST])
        d.contacts = int(t[kernel.CONTACTS])

    def _grow_memory(self, needed: int) -> None:
        cap = max(2 * len(self._memory.keys), needed)
        self._memory = kernel.memory(cap, self._memory, int(self._counters[kernel.COUNT]))
        self._args = None

    def _open_surface(self) -> None:
        """Where a link tore, its triangles leave the surface (the mesh opens there)."""
        keep = measure.intact_triangles(
            self._triangles, self.scene.topology.links, self._nodes.broken
        )
        self._triangles = np.ascontiguousarray(self._triangles[keep])
        self._args = self._layout_cache = None

    def _step_problem(self) -> tuple:
        """The arguments solver.solve_step gets in the next step (the problem as the kernels
        see it), without making the step: for tests of the solver's derivatives."""
        args = self._kernel_args()
        needed = kernel.contacts_needed(*args[:5], args[9])
        if needed > len(self._memory.keys):
            self._grow_memory(needed)
            args = self._kernel_args()
        model, nodes, bodies, layout, mem, counters, work, stats, _, buf = args
        count = kernel.prepare(model, nodes, bodies, layout, mem, counters, buf)
        return kernel.arguments(model, layout, mem, work, stats, buf, count)

    def broken_links(self) -> np.ndarray:
        """(M,) bool in topology link order: the links broken so far."""
        return self._nodes.broken.copy()

    # -- LinkForces -----------------------------------------------------------------------
    def node_rotations(self) -> tuple[np.ndarray, np.ndarray]:
        if not self._n_rot:
            return unturned(len(self._nodes.x))
        return self._nodes.q.copy(), self._nodes.w.copy()

    def link_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """Read back from the kernels' own link arrays (``Model.springs`` / ``joints``, in the
        solver's order, with the coefficients as the last step left them), evaluated with
        the laws the kernels call, as the kernels combine them: a spring's damper along its
        vector while it acts; a joint's error and rate in the parent's frame, the rate with
        the parent's anchor turning as rho = R_b d0 (the kernels' linearisation)."""
        model, nodes = self._model, self._nodes
        x, v = nodes.x, nodes.v
        spring, damper = (np.full((self.scene.topology.n_links, 3), np.nan) for _ in range(2))
        real = model.link_index >= 0  # the slots that hold a link
        idx = model.link_index[real]
        s = model.springs
        if len(s.a):
            sa, sb = s.a[real], s.b[real]
            w = x[sb] - x[sa] - s.offset.T[real]
            lo, hi = s.lo[real], s.hi[real]
            acts = links.spring_acts_1(np.linalg.norm(w, axis=1), lo, hi)
            # on the child a: -dE/dx_a = +dE/dw
            spring[idx] = links.range_spring(w, lo, hi, s.k[real], hessian=False).grad
            damper[idx] = links.axial_damper(w, v[sb] - v[sa], s.c[real], acts)[0]
        j = model.joints
        if len(j.a):
            j = j._replace(
                a=j.a[real], b=j.b[real], d0=j.d0[:, real], k=j.k[real], c=j.c[real],
                limit=j.limit[real], kl=j.kl[real], cl=j.cl[real],
            )  # fmt: skip
            q, w_rot = self.node_rotations()
            r_b = Rotation.from_quat(q[j.b], scalar_first=True).as_matrix()
            rho = np.einsum("mij,jm->mi", r_b, j.d0)  # the anchor offset, turned with b
            e = np.einsum("mji,mj->mi", r_b, x[j.a] - x[j.b] - rho)  # R_b^T (...) in b's frame
            limit = float(j.limit[0])
            g = links.linear_drive(e, j.k, False).grad
            g = g + links.soft_limit(e, limit, j.kl, False).grad
            rate = v[j.a] - v[j.b] + np.cross(rho, w_rot[j.b])
            local = np.einsum("mji,mj->mi", r_b, rate)
            coef = j.c[:, None] + j.cl[:, None] * links.soft_limit_acts(e, limit)
            spring[idx] = -np.einsum("mij,mj->mi", r_b, g)
            damper[idx] = -np.einsum("mij,mj->mi", r_b, coef * local)
        return spring, damper

    def _layout(self) -> kernel.Layout:
        """Which unknowns are free, their inverse masses (the fallback descent's scale), the
        pinned nodes' unknowns, and the surface; kept until a pin or a body changes them."""
        if self._layout_cache is None:
            n, n_rot, b = len(self._nodes.x), self._n_rot, self._bodies
            pinned, model = self._nodes.pinned, self._model
            free = np.concatenate(
                [np.tile(~pinned, 3), np.tile(~pinned[:n_rot], 3), np.repeat(b.free, 6)]
            )
            moments = b.inertia.min(axis=1) if len(b) else np.zeros(0)
            inv_mass = np.concatenate(
                [np.tile(1.0 / model.node_mass, 3), np.tile(1.0 / model.node_inertia, 3),
                 (1.0 / np.stack([b.mass] * 3 + [moments] * 3, axis=1)).ravel()]
            )  # fmt: skip
            dofs = (n * np.arange(3)[:, None] + np.flatnonzero(pinned)).ravel()  # comp.-major
            rot = 3 * n + dofs if n_rot else np.zeros(0, np.int64)
            if len(self._last_change) != len(free):  # a body was added: no guess from before
                self._last_change = np.zeros(len(free))
                self._counters[kernel.HAS_LAST] = 0
            self._layout_cache = kernel.Layout(
                free, inv_mass, dofs.astype(np.int64), rot.astype(np.int64),
                self._last_change, self._triangles,
            )  # fmt: skip
        return self._layout_cache

    def set_node_forces(self, forces: np.ndarray | None) -> None:
        """External forces (N, 3) [N] on the nodes at every step until changed; None: none."""
        n = len(self._nodes.x)
        self._external = np.zeros((n, 3)) if forces is None else check_node_forces(forces, n)
        self._nodes.force[:] = self._node_weight + self._external

    def node_forces(self) -> np.ndarray:
        return self._external.copy()

    def state(self) -> State:
        if self._state_cache is None:
            b, nodes = self._bodies, self._nodes
            objs = self._object_body
            self._state_cache = State(
                time=self.time,
                node_positions=nodes.x.copy(),  # the kernel advances its arrays in place
                node_velocities=nodes.v.copy(),
                node_pinned=nodes.pinned.copy(),
                object_poses=np.concatenate([b.position[objs], b.quaternion[objs]], axis=1)
                if objs
                else np.zeros((0, 7)),
                object_velocities=b.velocity[objs] if objs else np.zeros((0, 6)),
            )
        return self._state_cache

    def _contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The last step's contacts: (C, 3) node, body A, body B; (C, 3) force on side A [N];
        (C, 3) the nodes of a surface contact's triangle."""
        mem, count = self._memory, int(self._counters[kernel.COUNT])
        return mem.index[:count], mem.force[:count], mem.triangle[:count]

    def _body_contact_forces(self, bodies: list[int]) -> np.ndarray:
        """(len(bodies), 3) net contact force on each of ``bodies`` over the last step."""
        out = np.zeros((len(bodies), 3))
        index, f, _ = self._contacts()  # f: on side A
        if not bodies or not len(f):
            return out
        where = np.full(len(self._bodies), -1)
        where[bodies] = np.arange(len(bodies))
        a, bb = index[:, 1], index[:, 2]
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
        self._state_cache = None
        return len(self._object_body) - 1

    def set_node_pinned(self, index: int, pinned: bool) -> None:
        """Pin a node where it is (it holds still), or release it."""
        check_pin_edit(self, index, bool(pinned))
        nodes = self._nodes
        nodes.pinned[index] = bool(pinned)
        nodes.node_free[index] = not pinned
        nodes.v[index] = 0.0
        self._state_cache = self._layout_cache = self._args = None

    def move_pinned_node(
        self, index: int, position: np.ndarray | tuple[float, float, float]
    ) -> None:
        """Drag a pinned node: it reaches ``position`` over the next step."""
        check_pin_edit(self, index)
        p = check_point("position", position)
        self._nodes.pin_velocity[index] = (p - self._nodes.x[index]) / self.scene.dt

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
        self._args = self._layout_cache = None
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
        p, q = check_point("position", position), check_quaternion(quaternion)
        b, body = self._bodies, self._pad_body[index]
        b.target_position[body], b.target_quaternion[body], b.target_on[body] = p, q, True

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
        index, force, tri = self._contacts()
        if len(force):
            pushing = np.abs(force).sum(axis=1) > 0
            node = index[:, 0]
            for p, body in enumerate(self._pad_body):
                mine = pushing & (index[:, 2] == body)
                touched[p] = set(node[mine & (node >= 0)].tolist())
                touched[p].update(tri[mine & (node == sv.TRIANGLE)].ravel().tolist())
        return forces, touched
