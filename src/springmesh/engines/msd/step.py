"""msd's whole step, compiled: ``advance`` runs n backward-Euler steps in one call.

Everything a step does happens here, in compiled code with the GIL released: the kinematic
bodies' velocities, the strain-dependent coefficients, finding the contacts and carrying
friction's memory over, the step's problem (``_prepare``), the solve (solver.solve_step), the
contacts' slip and forces, advancing positions and orientations, and tearing. Python only
builds the arrays (simulation.py) and reads them back.

The arrays that cross the boundary are named tuples, each a group that changes together:

- ``Model``: what the scene and the options fix (masses, links, laws, contact settings);
  the link coefficients are edited in place (strain-dependent links, tearing).
- ``Nodes``: the nodes' state (positions, velocities, orientations, pins, forces, broken
  links).
- ``Bodies``: rigid and kinematic bodies (shapes, poses, velocities, kinematic targets).
- ``Layout``: which unknowns are free, their inverse masses, the pinned unknowns, the last
  step's velocity change (the first guess), the surface triangles.
- ``Memory``: the contacts of the last step (friction's memory, the reports, their order by
  key) and the arrays the next step's contacts are found into, all of one capacity.
- ``Buffers``: the step's work arrays, the solver's among them (solver.Scratch), made when a
  size changes: no kernel allocates, and none counts references (solver.kernel).

``counters`` (int64): contacts in memory, whether ``last_change`` holds a step, the capacity a
step needed (0: it had room), whether a link tore where the surface must open. ``stats``
(float64): the solver's last step (Newton, CG, converged, residual). ``totals`` (float64):
the diagnostics summed over the steps (see TOTALS).

Why compiled as a whole: on small scenes the Python and numpy glue between the kernels
(about 0.3 ms a step) cost more than the physics (docs/msd.md, "The whole step compiled").
"""

from __future__ import annotations

import hashlib
import math
from collections import namedtuple
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np

from springmesh.engines.msd import contacts as ct
from springmesh.engines.msd import solver as sv
from springmesh.links import laws
from springmesh.links.laws import (
    drive_1,
    range_spring_1,
    soft_limit_1,
    strain_1,
    strain_coefficients_1,
)

Model = namedtuple(
    "Model",
    [
        "h", "gravity", "n_rot", "node_mass", "node_drag", "node_inertia",
        "node_angular_drag", "radius", "node_mu", "collider", "springs", "joints",
        # the links' laws beyond the step: strain-dependent coefficients and tearing
        "law", "rest", "k0", "c0", "alpha", "beta", "break_strain", "break_force",
        "limit_factor", "link_index",
        "ground", "ground_z", "ground_mu",
        # options
        "stiffness", "penetration", "load_stiffening", "tol", "rtol", "max_newton", "max_cg",
    ],
)  # fmt: skip
Nodes = namedtuple(
    "Nodes", ["x", "v", "q", "w", "pinned", "node_free", "pin_velocity", "force", "broken"]
)
Bodies = namedtuple(
    "Bodies",
    [
        "shape", "half", "radius", "mass", "inertia", "mu", "free", "position", "quaternion",
        "velocity", "bound", "target_on", "target_position", "target_quaternion", "last_turn",
    ],
)  # fmt: skip
# The links, in the solver's order (runs: simulation.link_runs); one of the two is empty.
Springs = namedtuple("Springs", ["a", "b", "offset", "lo", "hi", "k", "c", "runs"])
Joints = namedtuple(
    "Joints", ["a", "b", "d0", "k", "c", "ks", "cs", "limit", "kl", "cl", "theta0", "runs"]
)
Layout = namedtuple(
    "Layout", ["free", "inv_mass", "pinned_dofs", "pinned_rot_dofs", "last_change", "triangles"]
)
# Kinematic targets for the steps to come: before step s (s < len), each body b with
# on[s, b] gets position[s, b] and quaternion[s, b] as its target (a gripper's path handed
# over at once rather than one step a call). Empty: none.
Schedule = namedtuple("Schedule", ["on", "position", "quaternion"])
Memory = namedtuple(
    "Memory",
    ["keys", "slip", "lam", "index", "force", "triangle", "order",
     "found_i", "found_f", "found_t", "found_w"],
)  # fmt: skip
# The link passes' arrays, sized by the mesh: solver.StepWork without the contacts' arrays,
# which are the Buffers', sized by the contacts' capacity.
Work = namedtuple("Work", [f for f in sv.StepWork._fields if f not in ("contact_s", "contact_f")])
# The step's work arrays (sized by the simulation and the contacts' capacity, made anew when
# either changes): the step's problem as the solver takes it (velocities, positions and
# forces component-major, node and body rotations, body mass matrices and forces, the
# contacts' carried slip and normal force, their blocks and forces), scratch of the contact
# search and of the contacts' sort, and the solver's own (solver.Scratch).
Buffers = namedtuple(
    "Buffers",
    ["u", "u0", "x0", "force", "node_R", "rot_c", "body_R", "body_mass", "body_force",
     "slip", "lam", "contact_s", "contact_f", "reach", "arms", "order", "solve"],
)  # fmt: skip

# the link laws of Model.law
AXIAL, UNITY, CONFIGURABLE = 0, 1, 2
# counters
COUNT, HAS_LAST, NEEDED, TORE = 0, 1, 2, 3
N_COUNTERS = 4
# totals
STEPS, NEWTON, CG, UNCONVERGED, WORST, DEEPEST, CONTACTS = range(7)
N_TOTALS = 7


def schedule(on: np.ndarray, position: np.ndarray, quaternion: np.ndarray) -> Schedule:
    return Schedule(np.ascontiguousarray(on, np.bool_), np.ascontiguousarray(position, float),
                    np.ascontiguousarray(quaternion, float))  # fmt: skip


NO_SCHEDULE = schedule(np.zeros((0, 0), bool), np.zeros((0, 0, 3)), np.zeros((0, 0, 4)))


def memory(cap: int, old: Memory | None = None, count: int = 0) -> Memory:
    """Contact arrays of capacity ``cap``, the first ``count`` of ``old``'s kept."""
    new = Memory(
        np.zeros(cap, np.int64), np.zeros((cap, 3)), np.zeros(cap), np.zeros((cap, 3), np.int64),
        np.zeros((cap, 3)), np.zeros((cap, 3), np.int64), np.zeros(cap, np.int64),
        np.zeros((cap, 4), np.int64), np.zeros((cap, 12)), np.zeros((cap, 3), np.int64),
        np.zeros((cap, 3)),
    )  # fmt: skip
    if old is not None:
        for a, b in zip(new[:7], old[:7], strict=True):
            a[:count] = b[:count]
    return new


def buffers(n: int, n_rot: int, n_bodies: int, cap: int) -> Buffers:
    """The step's work arrays for n nodes (n_rot of them rotating), n_bodies bodies and room
    for ``cap`` contacts."""
    nu = 3 * n + 3 * n_rot + 6 * n_bodies
    z = np.zeros
    return Buffers(
        z(nu), z(nu), z((3, n)), z((3, n)), z((n_rot, 3, 3)), z((3, 3, n_rot)),
        z((n_bodies, 3, 3)), z((n_bodies, 6, 6)), z((n_bodies, 6)), z((cap, 3)), z(cap),
        z((cap, 6)), z((cap, 3)), z(n_bodies), z((ct.SURFACE_POINTS - 1, 3)),
        z(cap, np.int64), sv.scratch(nu, n, n_rot, n_bodies, cap),
    )  # fmt: skip


@sv.kernel
def _kinematic_velocities(h, bodies):
    """A kinematic body's velocity over this step: to its target (else it holds still)."""
    for b in range(bodies.mass.shape[0]):
        if bodies.free[b]:
            continue
        for k in range(6):
            bodies.velocity[b, k] = 0.0
        if not bodies.target_on[b]:
            continue
        for k in range(3):
            bodies.velocity[b, k] = (bodies.target_position[b, k] - bodies.position[b, k]) / h
        t, q = bodies.target_quaternion, bodies.quaternion
        wx, wy, wz = sv.turn_between(
            t[b, 0], t[b, 1], t[b, 2], t[b, 3], q[b, 0], -q[b, 1], -q[b, 2], -q[b, 3]
        )  # the turn q_target q^-1
        bodies.velocity[b, 3], bodies.velocity[b, 4], bodies.velocity[b, 5] = wx / h, wy / h, wz / h


@sv.kernel
def _link_variable(model, nodes, li):
    """The variable of link li's law (the order the solver's arrays have): w = x_b - x_a -
    offset for Spring Joints, the anchor error e = R_b^T (x_a - x_b) - d0 for Configurable
    Joints."""
    x = nodes.x
    if model.law == CONFIGURABLE:
        j = model.joints
        a, b = j.a[li], j.b[li]
        rx, ry, rz = x[a, 0] - x[b, 0], x[a, 1] - x[b, 1], x[a, 2] - x[b, 2]
        if model.n_rot > 0:  # into the parent's frame: R_b^T r
            q = nodes.q  # R_b^T r = r turned by q_b^-1
            w, qx, qy, qz = q[b, 0], -q[b, 1], -q[b, 2], -q[b, 3]
            tx = 2.0 * (qy * rz - qz * ry)
            ty = 2.0 * (qz * rx - qx * rz)
            tz = 2.0 * (qx * ry - qy * rx)
            rx, ry, rz = (
                rx + w * tx + (qy * tz - qz * ty),
                ry + w * ty + (qz * tx - qx * tz),
                rz + w * tz + (qx * ty - qy * tx),
            )
        return rx - j.d0[0, li], ry - j.d0[1, li], rz - j.d0[2, li]
    s = model.springs
    a, b = s.a[li], s.b[li]
    return (
        x[b, 0] - x[a, 0] - s.offset[0, li],
        x[b, 1] - x[a, 1] - s.offset[1, li],
        x[b, 2] - x[a, 2] - s.offset[2, li],
    )


@sv.kernel
def _set_coefficients(model, li, k, c):
    if model.law == CONFIGURABLE:
        j = model.joints
        j.k[li], j.c[li] = k, c
        # links.cj_limit_coefficients, for k and c as the strain makes them this step
        j.kl[li], j.cl[li] = model.limit_factor * k, model.limit_factor * c
    else:
        model.springs.k[li], model.springs.c[li] = k, c


@sv.kernel
def _update_coefficients(model, nodes):
    """k = k0 + (strain alpha)^2, c = c0 + (strain beta)^2 at the start of the step (a broken
    link's k0 and c0 are 0 and stay so)."""
    for li in range(model.link_index.shape[0]):
        t = model.link_index[li]
        if t < 0 or nodes.broken[t]:  # an empty slot (simulation.link_runs) or a torn link
            continue
        wx, wy, wz = _link_variable(model, nodes, li)
        s = strain_1(wx, wy, wz, model.rest[li], model.law == AXIAL)
        k, c = strain_coefficients_1(model.k0[li], model.c0[li], s, model.alpha, model.beta)
        _set_coefficients(model, li, k, c)


@sv.kernel
def _tear(model, nodes, layout, counters):
    """Break, for good, the links that passed the material's strain or static force (its
    spring's, at the base stiffness)."""
    torn = False
    for li in range(model.link_index.shape[0]):
        t = model.link_index[li]
        if t < 0 or nodes.broken[t]:
            continue
        wx, wy, wz = _link_variable(model, nodes, li)
        strain = strain_1(wx, wy, wz, model.rest[li], model.law == AXIAL)
        k0 = model.k0[li]
        if model.law == CONFIGURABLE:
            _, fx, fy, fz = drive_1(wx, wy, wz, k0)
            lim = soft_limit_1(wx, wy, wz, model.joints.limit[li], model.limit_factor * k0)
            fx, fy, fz = fx + lim[1], fy + lim[2], fz + lim[3]
        else:
            s = model.springs
            r = range_spring_1(wx, wy, wz, s.lo[li], s.hi[li], k0)
            fx, fy, fz = r[1], r[2], r[3]
        force = math.sqrt(fx * fx + fy * fy + fz * fz)
        if strain > model.break_strain or force > model.break_force:
            nodes.broken[t] = True
            model.k0[li] = model.c0[li] = 0.0
            _set_coefficients(model, li, 0.0, 0.0)
            if model.law == CONFIGURABLE:
                model.joints.ks[li] = model.joints.cs[li] = 0.0
            torn = True
    if torn and layout.triangles.shape[0] > 0:
        counters[TORE] = 1  # the surface opens: Python takes the torn links' triangles out


@sv.kernel
def _find(model, nodes, bodies, layout, mem, buf):
    """The step's contacts into mem.found_*; returns how many (written up to the capacity)."""
    cap = mem.found_i.shape[0]
    b, R = bodies, buf.body_R
    count = ct.find_contacts(
        model.h, nodes.x, nodes.v, model.collider, nodes.node_free, model.radius,
        model.node_mass, model.node_mu, b.shape, R, b.position, b.velocity, b.half, b.radius,
        b.bound, b.mass, b.free, b.mu, model.ground, model.ground_z, model.ground_mu,
        model.stiffness, mem.found_i, mem.found_f, cap, buf.reach,
    )  # fmt: skip
    if layout.triangles.shape[0] > 0 and b.mass.shape[0] > 0:
        count = ct.find_surface_contacts(
            model.h, nodes.x, nodes.v, layout.triangles, nodes.node_free, model.radius,
            model.node_mass, model.node_mu, b.shape, R, b.position, b.velocity, b.half,
            b.radius, b.bound, b.mass, b.free, b.mu, model.stiffness, mem.found_i,
            mem.found_f, mem.found_t, mem.found_w, count, cap, buf.arms,
        )  # fmt: skip
    return count


@sv.kernel
def _begin(model, nodes, bodies, layout, mem, buf):
    """The start of a step, up to the contacts (the bodies' rotations into buf.body_R):
    returns the contact count."""
    sv.quat_matrices(bodies.quaternion, buf.body_R)
    _kinematic_velocities(model.h, bodies)
    if model.alpha > 0.0 or model.beta > 0.0:
        _update_coefficients(model, nodes)
    return _find(model, nodes, bodies, layout, mem, buf)


@sv.njit(inline="always")
def _contacts(mem, buf, C):
    """The step's C contacts as the solver takes them (solver.evaluate): views of the ones
    found (mem.found_*) and of their carried slip and normal force (buf)."""
    fi, ff = mem.found_i, mem.found_f
    return (
        fi[:C, 0], fi[:C, 1], ff[:C, 0:3], fi[:C, 2], ff[:C, 3:6], ff[:C, 6:9], ff[:C, 9],
        ff[:C, 10], ff[:C, 11], buf.slip[:C], buf.lam[:C], mem.found_t[:C], mem.found_w[:C],
    )  # fmt: skip


@sv.njit(inline="always")
def _arguments(model, layout, mem, work, stats, buf, C):
    """The arguments of solver.solve_step for this step, over the arrays ``_prepare`` filled
    (views only: the same function, run as Python, gives tests the problem as numpy views)."""
    step_nodes = (
        model.h, model.n_rot, model.node_mass, model.node_drag, model.node_inertia,
        model.node_angular_drag, buf.x0, buf.force, buf.rot_c,
    )  # fmt: skip
    step_work = sv.with_contacts(work, buf.contact_s[:C], buf.contact_f[:C])
    settings = (
        model.tol, model.rtol, model.max_newton, model.max_cg,
        int(stats[0]),  # the last step's Newton iterations (solve_step's first forcing)
    )  # fmt: skip
    return (
        buf.u, buf.u0, layout.free, layout.inv_mass, step_nodes, model.springs, model.joints,
        (buf.body_mass, buf.body_force), _contacts(mem, buf, C), step_work, settings, stats,
        buf.solve,
    )  # fmt: skip


@sv.kernel
def _prepare(model, nodes, bodies, layout, mem, counters, buf, count):
    """This step's problem into ``buf`` (see _arguments): the contacts' carried friction,
    the rotations, positions and forces component-major, the bodies' mass matrices, the
    velocities at the start and the first guess."""
    n_rot = model.n_rot
    n, nb = nodes.x.shape[0], bodies.mass.shape[0]
    C = count
    c_node, _, _, _, _, c_normal, _, c_kappa, _, slip, lam, _, _ = _contacts(mem, buf, C)
    # Friction's memory: the last step's contacts, matched by key.
    P = counters[COUNT]
    ct.carry_contacts(
        mem.found_i[:C, 3], c_normal, mem.keys, mem.order[:P], mem.slip, mem.lam,
        mem.index[:, 2], bodies.last_turn, slip, lam,
    )  # fmt: skip
    # With contact_penetration a node's contact stiffens with its load: the last step's
    # normal force over that fraction of the node radius, so that a heavy load does not sink
    # into the spheres while a light one keeps a soft contact, which Newton converges on
    # fast; between contact_stiffness and load_stiffening times it (without the cap, a pad
    # that closes to a fixed width would raise the force and the stiffness for ever).
    if model.penetration > 0.0:
        scale = 1.0 / (model.penetration * model.radius)
        for c in range(C):
            if c_node[c] != sv.WORLD:  # side A a node or a surface triangle, not a body
                base = c_kappa[c]
                c_kappa[c] = min(max(lam[c] * scale, base), model.load_stiffening * base)
    # Node rotations at the start of the step (component-major), each joint's relative one.
    Rc = buf.rot_c
    if n_rot > 0:
        Rn = buf.node_R
        sv.quat_matrices(nodes.q, Rn)
        j = model.joints
        sv.relative_rotations(nodes.q, j.a, j.b, Rn, j.theta0)
        for r in range(3):
            for c in range(3):
                for i in range(n_rot):
                    Rc[r, c, i] = Rn[i, r, c]
    x0, force = buf.x0, buf.force
    for d in range(3):
        for i in range(n):
            x0[d, i] = nodes.x[i, d]
            force[d, i] = nodes.force[i, d]
    body_mass, body_force, R = buf.body_mass, buf.body_force, buf.body_R
    for b in range(nb):
        m = bodies.mass[b]
        for r in range(6):
            body_force[b, r] = 0.0
            for c in range(6):
                body_mass[b, r, c] = 0.0
        for r in range(3):
            body_mass[b, r, r] = m
            for c in range(3):  # R diag(I) R^T
                s = 0.0
                for k in range(3):
                    s += R[b, r, k] * bodies.inertia[b, k] * R[b, c, k]
                body_mass[b, 3 + r, 3 + c] = s
        body_force[b, 2] = -model.gravity * m
    # Unknowns: node velocities, node angular velocities, body velocities.
    rot_off, body_off = 3 * n, 3 * n + 3 * n_rot
    nu = body_off + 6 * nb
    u0, u = buf.u0, buf.u
    for d in range(3):
        for i in range(n):
            u0[d * n + i] = nodes.v[i, d]
        for i in range(n_rot):
            u0[rot_off + d * n_rot + i] = nodes.w[i, d]
    for b in range(nb):
        for k in range(6):
            u0[body_off + 6 * b + k] = bodies.velocity[b, k]
    pinned, pinned_rot = layout.pinned_dofs, layout.pinned_rot_dofs
    for t in range(pinned.shape[0]):
        j = pinned[t]
        d = 0 if j < n else (1 if j < 2 * n else 2)  # j's component, without dividing by n
        u0[j] = nodes.pin_velocity[j - d * n, d]
    for t in range(pinned_rot.shape[0]):
        u0[pinned_rot[t]] = 0.0
    last = layout.last_change
    guess = counters[HAS_LAST] and last.shape[0] == nu
    for j in range(nu):
        # The first guess: the last step's velocity change again (the motion is smooth where
        # it is damped; a guess never changes the answer, only the work).
        u[j] = u0[j] + last[j] if guess and layout.free[j] else u0[j]


@sv.kernel
def _finish(model, nodes, bodies, layout, mem, counters, totals, args, buf):
    """After the solve: the contacts' slip and forces into memory, the diagnostics, and the
    state advanced by the step's velocities."""
    u, u0 = args[0], args[1]
    contacts, step_work, stats = args[8], args[9], args[11]
    h, n_rot = model.h, model.n_rot
    n, nb = nodes.x.shape[0], bodies.mass.shape[0]
    rot_off, body_off = 3 * n, 3 * n + 3 * n_rot
    deepest = ct.finish_contacts(u, n, h, body_off, rot_off if n_rot else -1, contacts)
    C = contacts[0].shape[0]
    totals[STEPS] += 1
    totals[NEWTON] += stats[0]
    totals[CG] += stats[1]
    totals[UNCONVERGED] += 1.0 if stats[2] == 0.0 else 0.0
    totals[WORST] = max(totals[WORST], stats[3])
    totals[DEEPEST] = max(totals[DEEPEST], deepest)
    totals[CONTACTS] = C
    fi = mem.found_i
    for c in range(C):
        mem.keys[c] = fi[c, 3]
        mem.lam[c] = contacts[10][c]
        for k in range(3):
            mem.slip[c, k] = contacts[9][c, k]
            mem.index[c, k] = fi[c, k]
            mem.force[c, k] = step_work.contact_f[c, k]
            mem.triangle[c, k] = contacts[11][c, k]
    ct.key_order(mem.keys[:C], mem.order[:C], buf.order[:C])  # the next step looks them up
    counters[COUNT] = C
    # Advance.
    last = layout.last_change
    if last.shape[0] == u.shape[0]:
        for j in range(u.shape[0]):
            last[j] = u[j] - u0[j]
        counters[HAS_LAST] = 1
    for d in range(3):
        for i in range(n):
            nodes.v[i, d] = u[d * n + i]
            nodes.x[i, d] += h * nodes.v[i, d]
            nodes.pin_velocity[i, d] = 0.0
        for i in range(n_rot):
            nodes.w[i, d] = u[rot_off + d * n_rot + i]
    if n_rot > 0:
        sv.integrate_rotations(nodes.q, nodes.w, h)
    if nb > 0:
        for b in range(nb):
            for k in range(6):
                bodies.velocity[b, k] = u[body_off + 6 * b + k]
            for k in range(3):
                bodies.last_turn[b, k] = h * bodies.velocity[b, 3 + k]
                bodies.position[b, k] += h * bodies.velocity[b, k]
        sv.integrate_rotations(bodies.quaternion, bodies.velocity[:, 3:], h)
        for b in range(nb):
            if bodies.target_on[b]:
                for k in range(3):
                    bodies.position[b, k] = bodies.target_position[b, k]
                for k in range(4):
                    bodies.quaternion[b, k] = bodies.target_quaternion[b, k]
                bodies.target_on[b] = False
    if model.break_strain < np.inf or model.break_force < np.inf:
        _tear(model, nodes, layout, counters)


def sources_digest() -> str:
    """A digest of every source compiled into the whole step. numba's cache checks only the
    file of the function it caches, so a cached ``advance`` would keep an old solver.py,
    contacts.py or links.py inside it; with the digest among its closure's values (which
    numba's cache key includes) a change to any of them compiles it afresh."""
    here = Path(__file__).parent
    files = [here / "solver.py", here / "contacts.py", here / "step.py", Path(laws.__file__)]
    return hashlib.sha256(b"".join(f.read_bytes() for f in files)).hexdigest()


def _entry_points(sources: str) -> tuple:
    """The compiled entry points, cached with everything they call inside (see
    ``sources_digest``)."""

    @sv.njit(cache=True, refcounts=False)
    def advance(steps, plan, model, nodes, bodies, layout, mem, counters, work, stats, totals, buf):
        """Up to ``steps`` steps, the kinematic targets of ``plan`` (a Schedule) set before
        each of its steps, in ``buf``'s arrays (Buffers); returns how many were made. It
        stops early where Python must act: a step found more contacts than ``mem`` holds
        (``counters[NEEDED]``: the capacity it needs; the step is made again with room), or
        a link tore and the surface must open (``counters[TORE]``)."""
        if not sources:
            raise ValueError("no sources")
        counters[NEEDED] = counters[TORE] = 0
        for s in range(steps):
            if s < plan.on.shape[0]:
                for b in range(plan.on.shape[1]):
                    if plan.on[s, b]:
                        bodies.target_on[b] = True
                        for k in range(3):
                            bodies.target_position[b, k] = plan.position[s, b, k]
                        for k in range(4):
                            bodies.target_quaternion[b, k] = plan.quaternion[s, b, k]
            count = _begin(model, nodes, bodies, layout, mem, buf)
            if count > mem.found_i.shape[0]:
                counters[NEEDED] = count
                return s
            _prepare(model, nodes, bodies, layout, mem, counters, buf, count)
            args = _arguments(model, layout, mem, work, stats, buf, count)
            sv.solve_step(*args)
            _finish(model, nodes, bodies, layout, mem, counters, totals, args, buf)
            if counters[TORE]:
                return s + 1
        return steps

    @sv.njit(cache=True, refcounts=False)
    def contacts_needed(model, nodes, bodies, layout, mem, buf):
        """How many contacts the next step will have (``prepare`` needs room for them)."""
        if not sources:
            raise ValueError("no sources")
        return _begin(model, nodes, bodies, layout, mem, buf)

    @sv.njit(cache=True, refcounts=False)
    def prepare(model, nodes, bodies, layout, mem, counters, buf):
        """The next step's problem into ``buf`` without making the step, where ``mem`` has
        room for its contacts (``contacts_needed``); returns the contact count (tests take
        the problem from there: ``arguments``)."""
        if not sources:
            raise ValueError("no sources")
        count = _begin(model, nodes, bodies, layout, mem, buf)
        _prepare(model, nodes, bodies, layout, mem, counters, buf, count)
        return count

    return advance, contacts_needed, prepare


advance, contacts_needed, prepare = _entry_points(sources_digest())
arguments = _arguments.py_func  # the solver's arguments over a prepared step, as numpy views


def entry(args: tuple) -> Callable[..., int] | None:
    """``advance``'s compiled entry point for ``args`` (all but ``steps`` and ``plan``), where
    it is compiled for their types, else None. Calling it skips numba's dispatch, which types
    every array of the nested tuples anew at each call: on a 2x2-cell scene a step inside
    ``step(n)`` costs 6 us, and ``step(1)`` 36 us through the dispatcher, 10 us through
    this (docs/msd.md, "Fixed cost"). The entry point unboxes the types it was compiled for:
    ask again whenever an argument is replaced."""
    try:
        sig = tuple(numba.typeof(a) for a in (0, NO_SCHEDULE, *args))
        compiled = advance.overloads.get(sig)
        return None if compiled is None else compiled.entry_point
    except Exception:  # noqa: BLE001 - numba's own interface: the dispatcher still works
        return None


def cached() -> bool | None:
    """Whether numba's cache holds ``advance`` for these sources (None: it cannot be asked;
    the cache's interface is numba's own)."""
    try:
        cache = advance._cache
        index = cache._cache_file._load_index()
        codegen = advance.targetctx.codegen()
        return any(cache._index_key(key[0], codegen) == key for key in index)
    except Exception:  # noqa: BLE001 - a private interface: say nothing rather than fail
        return None
