"""The msd engine's compiled solver: one backward-Euler step as energy minimisation.

Unknowns are the velocities u of the step, in one flat vector: the nodes' translations
component-major ([vx (n), vy (n), vz (n)]), then the nodes' rotations the same way (only for
Configurable Joints with free rotation), then 6 per rigid body (linear, angular; world
frame). The step minimises the incremental potential

    Phi(u) = 1/2 (u - u0)^T M (u - u0) + 1/2 u^T D u - h f . u   inertia, drag, forces
           + sum_links U_l(x0 + h u) + h 1/2 (J_l u)^T C_l (J_l u)  links (springmesh.links)
           + sum_contacts U_c(gap, slip)                          contact and friction

whose gradient is the backward-Euler residual and whose Hessian is M + D + h C + h^2 K. It
is minimised by Newton iterations with a block-Jacobi preconditioned CG and an Armijo line
search, so Phi never rises: the step is stable for any stiffness, damping and dt. The links'
Hessian blocks are evaluated once per step, at the first guess (the chord method: the
springs barely turn within a step, and each iteration then costs one gradient pass); the
contacts' blocks follow every iterate. A step ends when every unknown's residual, as a
velocity (its block-Jacobi correction P^-1 grad), is below the tolerance: at rest that is the
static equilibrium.

Rotations inside a step are linearised about the start of the step (R' = exp(h w) R, to
first order in the Jacobians); the orientations themselves are integrated exactly
(``integrate_rotations``).

Contacts are points between side A (a node or a body point) and side B (a body point or the
world), from contacts.py: normal n (from B to A), gap g0, arms from the bodies' centres.
During the step the gap is linear in u, g = g0 + n . (h u_rel). Normal: U = 1/2 kappa
min(g, 0)^2. Friction: a tangential spring of the same stiffness on the slip s = s0 +
(h u_rel)_t since the contact began, capped at the Coulomb force mu lambda (lambda: the
normal force of the last step): a Huber energy, convex and C1. Below the cap the contact
sticks (no creep); above it, it slides with the kinetic force and its anchor follows
(Cundall and Strack's spring-slider).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit as _njit
from numba.core import compiler as _compiler

from springmesh.links.laws import (
    axial_damper_1,
    drive_1,
    range_spring_1,
    soft_limit_1,
    spring_acts_1,
)

WORLD = -1  # a contact side that is the world (the ground)
TRIANGLE = -2  # a contact's side A that is a point of a surface triangle (surface contact)
# Penetration below a nanometre is touching, not pushing: a pad placed exactly at a surface
# must not register a force from round-off in its coordinates.
SKIN = 1e-9  # [m]

# numpy's error model (no ZeroDivisionError checks in the inner loops) and no fast math: with
# LLVM free to reassociate, a process that compiled the kernels and one that loaded them from
# numba's cache disagreed in the sixth digit after a few hundred steps; the reductions that
# reassociation made fast (dot products, the energies) are summed in eight lanes in the
# source's own order instead (lane_sum, dot), as fast as before (docs/msd.md, "The same
# answer in every process"). The kernels release the GIL, so that independent simulations
# step on several threads (springmesh.batch). They are not cached one by one: step.py's entry
# points are, with everything they call inside (numba checks only a function's own file).
FLAGS = dict(cache=False, nogil=True, error_model="numpy")


class _NoAliasCompiler(_compiler.CompilerBase):
    """numba's nopython pipeline with the kernels' array arguments marked ``noalias``.

    Without it LLVM must prove at run time that a loop's stores miss its loads, gives up
    beyond a few arrays ("too many memory checks needed"), and leaves the link loops scalar.
    On the paper's 10,100 links, the loop of a step's first gradient pass took 0.28 ms alone,
    0.10 ms with ``noalias`` (vector code); the whole pass 0.36 -> 0.21 ms. The contract it
    asks for: no kernel is called with two arguments that share memory where one is written.
    """

    def define_pipelines(self):
        self.state.flags.noalias = True
        return [_compiler.DefaultPassBuilder.define_nopython_pipeline(self.state)]


def njit(*args, refcounts: bool = True, **kwargs):
    """numba's njit with the engine's flags (and ``noalias`` arrays: _NoAliasCompiler).

    ``refcounts=False`` compiles a kernel without numba's reference counting, for kernels
    that allocate nothing (numba refuses to compile one that does, so the flag cannot hide
    a leak): every call otherwise counts a reference up and down for each array it is handed
    and each view it makes, and the kernels take some fifty. Measured, the Hessian product
    alone: 1.09 -> 0.37 us a call on a 1x1-cell scene, 2.02 -> 0.82 on 5x5, 41 -> 31 on the
    paper's 50x50 (docs/msd.md, "Fixed cost")."""
    if not refcounts:
        kwargs["_nrt"] = False
    return _njit(*args, **{**FLAGS, "pipeline_class": _NoAliasCompiler, **kwargs})


def kernel(fn):
    """A kernel that allocates nothing: ``njit(refcounts=False)``."""
    return njit(refcounts=False)(fn)


# The link passes' arrays of one step, as the solver reads them (step._arguments makes it from
# step.Work and the step's contact arrays): the links' blocks made by the first pass
# (``evaluate(first=True)``, or anew where solve_step says), the nodes' diagonal blocks, the
# contacts' blocks and forces at the iterate, scratch and the record of which laws acted.
StepWork = namedtuple(
    "StepWork",
    [
        # springs (m): the damper's direction (3, m) and coefficient, the block (6, m)
        "damp_n", "damp_c", "spring_h",
        # joints: the parent's anchor rho = R_b d0 (3, j), the block (6, j), the angular h^2 k_s
        # + h c_s (j,)
        "rho", "joint_h", "joint_ht",
        # the nodes' diagonal blocks (6, n), a rotating node's rotation block (n_rot, 6) and its
        # translation-rotation block (n_rot, 3, 3)
        "diag", "diag_r", "diag_x",
        # the contacts' blocks (C, 6) and forces (C, 3) at the iterate
        "contact_s", "contact_f",
        # three (3, m) scratch arrays of a link pass; an energy per node or link (summed by
        # lane_sum in a fixed order)
        "link_scratch", "energy",
        # each spring acting (1) or in its dead band (0) where its block was made (m,); each
        # joint's axes beyond its soft limit there, as bits (j,); how many links' laws
        # switched since, at the last iterate evaluated (1,)
        "acts", "limit_acts", "switched",
    ],
)  # fmt: skip


# The solve's work arrays, allocated when the simulation's sizes change rather than in every
# step (so that the kernels allocate nothing and run without reference counts: ``kernel``).
Scratch = namedtuple(
    "Scratch",
    [
        # (unknowns,): the gradient at the iterate and at the trial point, CG's vectors, the
        # trial point
        "grad", "grad_t", "d", "r", "z", "q", "hp", "ut",
        # the trial point's contact blocks and forces (capacity, 6), (capacity, 3)
        "contact_s", "contact_f",
        # the preconditioner: the nodes' diagonal blocks with the contacts' (6, n), their
        # inverses (6, n), a rotating node's coupled inverse (15, n_rot), its rotation block
        # (n_rot, 6) and coupling (n_rot, 3, 3), the bodies' blocks and inverses (K, 6, 6),
        # and a 3x3 and a 6-vector for one node's Schur complement
        "diag", "node_inv", "coupled_inv", "rot_blocks", "cross", "blocks", "body_inv", "w",
        "sym",
    ],
)  # fmt: skip


def scratch(n_unknowns: int, n_nodes: int, n_rot: int, n_bodies: int, cap: int) -> Scratch:
    """Work arrays for a solve of these sizes (``cap``: the contacts' capacity)."""
    z = np.zeros
    return Scratch(
        *(z(n_unknowns) for _ in range(8)), z((cap, 6)), z((cap, 3)), z((6, n_nodes)),
        z((6, n_nodes)), z((15, n_rot)), z((n_rot, 6)), z((n_rot, 3, 3)), z((n_bodies, 6, 6)),
        z((n_bodies, 6, 6)), z((3, 3)), z(6),
    )  # fmt: skip


# -- 3x3 symmetric blocks, stored as (xx, xy, xz, yy, yz, zz) ---------------------------------
@njit(inline="always")
def _row_sym(S, i):
    """Block i of S (k, 6), stored by rows (the contacts)."""
    return S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5]


@njit(inline="always")
def _col_sym(S, i):
    """Block i of S (6, k), stored by columns (the links: component-major, see link_runs)."""
    return S[0, i], S[1, i], S[2, i], S[3, i], S[4, i], S[5, i]


@njit(inline="always")
def _mul_sym(s, px, py, pz):
    """s p for a symmetric block s = (xx, xy, xz, yy, yz, zz)."""
    return (
        s[0] * px + s[1] * py + s[2] * pz,
        s[1] * px + s[3] * py + s[4] * pz,
        s[2] * px + s[4] * py + s[5] * pz,
    )


@njit(inline="always")
def _add_cross_sym(D, i, s, rx, ry, rz, scale):
    """D[i] += scale [r]x^T s [r]x (sym rows): the rotational block of an arm r."""
    s00, s01, s02, s11, s12, s22 = s
    # columns of [r]x: r x e_x = (0, rz, -ry), r x e_y = (-rz, 0, rx), r x e_z = (ry, -rx, 0)
    c = ((0.0, rz, -ry), (-rz, 0.0, rx), (ry, -rx, 0.0))
    idx = ((0, 0, 0), (0, 1, 1), (0, 2, 2), (1, 1, 3), (1, 2, 4), (2, 2, 5))
    for m in range(6):
        p, q, e = idx[m]
        ax, ay, az = c[p]
        bx, by, bz = c[q]
        tx = s00 * bx + s01 * by + s02 * bz
        ty = s01 * bx + s11 * by + s12 * bz
        tz = s02 * bx + s12 * by + s22 * bz
        D[i, e] += scale * (ax * tx + ay * ty + az * tz)


@njit(inline="always")
def _add_cross(X, i, s, rx, ry, rz, scale):
    """X[i] -= scale s [r]x: the block that couples node i's translation (rows) with its
    rotation (columns) through a point at arm r that moves with v + w x r (a contact on the
    node's sphere, or a joint's anchor on its parent), s the point's block."""
    s00, s01, s02, s11, s12, s22 = s
    c = ((0.0, rz, -ry), (-rz, 0.0, rx), (ry, -rx, 0.0))  # columns of [r]x
    for j in range(3):
        cx, cy, cz = c[j]
        X[i, 0, j] -= scale * (s00 * cx + s01 * cy + s02 * cz)
        X[i, 1, j] -= scale * (s01 * cx + s11 * cy + s12 * cz)
        X[i, 2, j] -= scale * (s02 * cx + s12 * cy + s22 * cz)


@njit(inline="always")
def _sym3_inverse(a, b, c, d, e, f):
    """Inverse of the symmetric 3x3 (xx, xy, xz, yy, yz, zz), the same six; 0 if singular."""
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    det = a * c00 + b * c01 + c * c02
    inv = 1.0 / det if det != 0.0 else 0.0
    return (
        c00 * inv, c01 * inv, c02 * inv, (a * f - c * c) * inv, (b * c - a * e) * inv,
        (a * d - b * b) * inv,
    )  # fmt: skip


@njit(inline="always")
def _coupled_inverse_1(i, n, diag, diag_r, cross, free, a_inv, coupled, w, sym):
    """_coupled_inverse for node i alone."""
    if not (free[i] and free[3 * n + i]):
        for e in range(6):
            a_inv[e, i] = 0.0
        for e in range(15):
            coupled[e, i] = 0.0
        return
    ai = _sym3_inverse(diag[0, i], diag[1, i], diag[2, i], diag[3, i], diag[4, i], diag[5, i])
    for e in range(6):
        a_inv[e, i] = ai[e]
    # W = A^-1 X, column by column
    for q in range(3):
        x0, x1, x2 = cross[i, 0, q], cross[i, 1, q], cross[i, 2, q]
        w[0, q] = ai[0] * x0 + ai[1] * x1 + ai[2] * x2
        w[1, q] = ai[1] * x0 + ai[3] * x1 + ai[4] * x2
        w[2, q] = ai[2] * x0 + ai[4] * x1 + ai[5] * x2
    for p in range(3):
        for q in range(3):
            coupled[3 * p + q, i] = w[p, q]
    # S = C - X^T W (symmetric), its inverse
    e = 0
    for p in range(3):
        for q in range(p, 3):
            sym[e] = diag_r[i, e] - (
                cross[i, 0, p] * w[0, q] + cross[i, 1, p] * w[1, q] + cross[i, 2, p] * w[2, q]
            )
            e += 1
    si = _sym3_inverse(sym[0], sym[1], sym[2], sym[3], sym[4], sym[5])
    for e in range(6):
        coupled[9 + e, i] = si[e]


@kernel
def _coupled_inverse(diag, diag_r, cross, free, a_inv, coupled, w, sym):
    """A rotating node's 6x6 block [[A, X], [X^T, C]] (translation A = diag[:, i], rotation
    C = diag_r[i], coupling X = cross[i]), by its Schur complement S = C - X^T A^-1 X: into
    a_inv (6, n) A^-1, and coupled (15, n) W = A^-1 X (9, row-major) and S^-1 (6). A fixed
    node's are zero."""
    n = diag.shape[1]
    for i in range(n):
        _coupled_inverse_1(i, n, diag, diag_r, cross, free, a_inv, coupled, w, sym)


# -- rotation matrices R[i] (one per node or body) on vectors -------------------------------
@njit(inline="always")
def turn(R, i, x, y, z):
    """R[i] v: from the frame of node or body i to the world."""
    return (
        R[i, 0, 0] * x + R[i, 0, 1] * y + R[i, 0, 2] * z,
        R[i, 1, 0] * x + R[i, 1, 1] * y + R[i, 1, 2] * z,
        R[i, 2, 0] * x + R[i, 2, 1] * y + R[i, 2, 2] * z,
    )


@njit(inline="always")
def turn_back(R, i, x, y, z):
    """R[i]^T v: from the world into the frame of node or body i."""
    return (
        R[i, 0, 0] * x + R[i, 1, 0] * y + R[i, 2, 0] * z,
        R[i, 0, 1] * x + R[i, 1, 1] * y + R[i, 2, 1] * z,
        R[i, 0, 2] * x + R[i, 1, 2] * y + R[i, 2, 2] * z,
    )


# -- the layout of the unknowns ---------------------------------------------------------------
# Node translations are stored component-major, [vx (n), vy (n), vz (n)], then the node
# rotations the same way, then 6 per body (v, w). The links are sorted into runs whose child
# and parent nodes are both consecutive (a grid's rows, by direction), so that a run's loop
# reads and writes contiguous memory and compiles to vector instructions: a Hessian product's
# springs 1.5-2x faster than a per-link gather and scatter (docs/msd.md, "How the kernels
# are laid out").
@njit(inline="always")
def nodes_view(v, n):
    """The (3, n) node-translation part of a flat vector."""
    return v[: 3 * n].reshape((3, n))


@njit(inline="always")
def rotations_view(v, n, n_rot):
    """The (3, n_rot) node-rotation part of a flat vector."""
    return v[3 * n : 3 * n + 3 * n_rot].reshape((3, n_rot))


# -- contact sides ---------------------------------------------------------------------------
@njit(inline="always")
def point_velocity(u, n, body_off, rot_off, node, body, arm, k):
    """Velocity of a contact side's point: a node's (v, plus w x r where nodes rotate,
    ``rot_off`` >= 0: the contact is on the sphere's surface), a body point's (v + w x r), or
    the world's (0)."""
    if node >= 0:
        vx, vy, vz = u[node], u[n + node], u[2 * n + node]
        if rot_off < 0:
            return vx, vy, vz
        o = rot_off + node
        wx, wy, wz = u[o], u[o + n], u[o + 2 * n]
    elif body < 0:
        return 0.0, 0.0, 0.0
    else:
        o = body_off + 6 * body
        vx, vy, vz = u[o], u[o + 1], u[o + 2]
        wx, wy, wz = u[o + 3], u[o + 4], u[o + 5]
    rx, ry, rz = arm[k, 0], arm[k, 1], arm[k, 2]
    return vx + wy * rz - wz * ry, vy + wz * rx - wx * rz, vz + wx * ry - wy * rx


# Contacts come in two kinds, stored in that order: point contacts (side A a node or a body
# point) and then, in surface contact, triangle contacts (side A a point of a surface
# triangle). Each kind has its own loop: one loop that branches between them, or helpers that
# take the contacts tuple, run 2-3x slower (numba then keeps reference counts in the loop).
@njit(inline="always")
def triangle_start(c_node):
    """Index of the first triangle contact (the contacts' count where there is none)."""
    k = c_node.shape[0]
    while k > 0 and c_node[k - 1] == TRIANGLE:
        k -= 1
    return k


@njit(inline="always")
def _relative_motion(ua, ub, h, c_normal, c_gap, ci):
    dx, dy, dz = h * (ua[0] - ub[0]), h * (ua[1] - ub[1]), h * (ua[2] - ub[2])
    dn = c_normal[ci, 0] * dx + c_normal[ci, 1] * dy + c_normal[ci, 2] * dz
    return dx, dy, dz, dn, c_gap[ci] + dn + SKIN


@njit(inline="always")
def contact_motion(
    u, n, h, body_off, rot_off, ci, c_node, c_body_a, c_arm_a, c_body_b, c_arm_b, c_normal, c_gap
):
    """Point contact ci over the step: relative displacement h u_rel (3), its normal part,
    and the gap at the end of the step (linear in u; a penetration under SKIN does not
    count)."""
    ua = point_velocity(u, n, body_off, rot_off, c_node[ci], c_body_a[ci], c_arm_a, ci)
    ub = point_velocity(u, n, body_off, rot_off, WORLD, c_body_b[ci], c_arm_b, ci)
    return _relative_motion(ua, ub, h, c_normal, c_gap, ci)


@njit(inline="always")
def triangle_velocity(u, n, tri, bary, ci):
    """Velocity of a surface triangle's point: its nodes' velocities weighted by the point's
    barycentric coordinates (the triangle is the nodes' shell: it does not turn with them)."""
    i, j, k = tri[ci, 0], tri[ci, 1], tri[ci, 2]
    wi, wj, wk = bary[ci, 0], bary[ci, 1], bary[ci, 2]
    return (
        wi * u[i] + wj * u[j] + wk * u[k],
        wi * u[n + i] + wj * u[n + j] + wk * u[n + k],
        wi * u[2 * n + i] + wj * u[2 * n + j] + wk * u[2 * n + k],
    )


@njit(inline="always")
def triangle_motion(u, n, h, body_off, ci, tri, bary, c_body_b, c_arm_b, c_normal, c_gap):
    """Triangle contact ci over the step, as contact_motion."""
    ua = triangle_velocity(u, n, tri, bary, ci)
    ub = point_velocity(u, n, body_off, -1, WORLD, c_body_b[ci], c_arm_b, ci)
    return _relative_motion(ua, ub, h, c_normal, c_gap, ci)


@njit(inline="always")
def _add_point_contact(
    g, n, body_off, rot_off, ci, c_node, c_body_a, c_arm_a, c_body_b, c_arm_b, fx, fy, fz, scale
):
    """g += scale J^T f for point contact ci: f on side A, -f on side B."""
    _add_to_side(g, n, body_off, rot_off, c_node[ci], c_body_a[ci], c_arm_a, ci, fx, fy, fz, scale)
    _add_to_side(g, n, body_off, rot_off, WORLD, c_body_b[ci], c_arm_b, ci, fx, fy, fz, -scale)


@njit(inline="always")
def _add_weighted(g, n, j, w, fx, fy, fz):
    g[j] += w * fx
    g[n + j] += w * fy
    g[2 * n + j] += w * fz


@njit(inline="always")
def _add_triangle_contact(g, n, body_off, ci, tri, bary, c_body_b, c_arm_b, fx, fy, fz, scale):
    """g += scale J^T f for triangle contact ci: f spread to the triangle's nodes by the
    point's weights, -f on the body."""
    _add_weighted(g, n, tri[ci, 0], scale * bary[ci, 0], fx, fy, fz)
    _add_weighted(g, n, tri[ci, 1], scale * bary[ci, 1], fx, fy, fz)
    _add_weighted(g, n, tri[ci, 2], scale * bary[ci, 2], fx, fy, fz)
    _add_to_side(g, n, body_off, -1, WORLD, c_body_b[ci], c_arm_b, ci, fx, fy, fz, -scale)


@njit(inline="always")
def _contact_law(ci, c_kappa, c_mu, c_lambda, c_normal, c_slip0, motion):
    """Contact ci's energy, force on side A (3) and Hessian block in the relative
    displacement (6), for its ``motion`` over the step (contact_motion): the normal penalty
    1/2 kappa min(g, 0)^2 and the friction's capped tangential spring (slip s0 + the step's
    tangential motion; Coulomb's cap mu lambda)."""
    dx, dy, dz, dn, gap = motion
    kap, mu, lam = c_kappa[ci], c_mu[ci], c_lambda[ci]
    nx, ny, nz = c_normal[ci, 0], c_normal[ci, 1], c_normal[ci, 2]
    sx, sy, sz = c_slip0[ci, 0], c_slip0[ci, 1], c_slip0[ci, 2]
    energy = 0.0
    fx = fy = fz = 0.0
    s0 = s1 = s2 = s3 = s4 = s5 = 0.0
    if gap < 0.0:
        energy += 0.5 * kap * gap * gap
        f = kap * gap
        fx, fy, fz = f * nx, f * ny, f * nz
        s0, s1, s2 = kap * nx * nx, kap * nx * ny, kap * nx * nz
        s3, s4, s5 = kap * ny * ny, kap * ny * nz, kap * nz * nz
    cap = mu * lam / kap  # the slip at which friction reaches mu lambda
    if cap > 0.0:
        tx, ty, tz = sx + dx - dn * nx, sy + dy - dn * ny, sz + dz - dn * nz
        t = math.sqrt(tx * tx + ty * ty + tz * tz)
        if t <= cap:  # sticking: a spring
            energy += 0.5 * kap * t * t
            q, p = kap, 0.0
        else:  # sliding: the constant kinetic force mu lambda along the slip
            energy += kap * cap * (t - 0.5 * cap)
            q = kap * cap / t
            p = q / (t * t)
        fx, fy, fz = fx + q * tx, fy + q * ty, fz + q * tz
        # q (I - n n^T) - p t t^T, t in the tangent plane
        s0 += q * (1.0 - nx * nx) - p * tx * tx
        s1 += -q * nx * ny - p * tx * ty
        s2 += -q * nx * nz - p * tx * tz
        s3 += q * (1.0 - ny * ny) - p * ty * ty
        s4 += -q * ny * nz - p * ty * tz
        s5 += q * (1.0 - nz * nz) - p * tz * tz
    return energy, fx, fy, fz, s0, s1, s2, s3, s4, s5


@njit(inline="always")
def _store_contact(contact_s, contact_f, ci, law):
    contact_s[ci, 0], contact_s[ci, 1], contact_s[ci, 2] = law[4], law[5], law[6]
    contact_s[ci, 3], contact_s[ci, 4], contact_s[ci, 5] = law[7], law[8], law[9]
    contact_f[ci, 0], contact_f[ci, 1], contact_f[ci, 2] = -law[1], -law[2], -law[3]


@njit(inline="always")
def _add_to_side(g, n, body_off, rot_off, node, body, arm, k, fx, fy, fz, sign):
    """g += sign J^T f for a contact side (a node: f, and r x f where nodes rotate; a body:
    f and r x f)."""
    if node >= 0:
        g[node] += sign * fx
        g[n + node] += sign * fy
        g[2 * n + node] += sign * fz
        if rot_off < 0:
            return
        o, stride = rot_off + node, n
    elif body >= 0:
        o = body_off + 6 * body
        g[o] += sign * fx
        g[o + 1] += sign * fy
        g[o + 2] += sign * fz
        o, stride = o + 3, 1
    else:
        return
    rx, ry, rz = arm[k, 0], arm[k, 1], arm[k, 2]
    g[o] += sign * (ry * fz - rz * fy)
    g[o + stride] += sign * (rz * fx - rx * fz)
    g[o + 2 * stride] += sign * (rx * fy - ry * fx)


@njit(inline="always")
def _add_body_block(block, b, arm, ci, S, scale):
    """block[b] += scale J^T S J for a body point with arm r: J = [I, -[r]x]."""
    rx, ry, rz = arm[ci, 0], arm[ci, 1], arm[ci, 2]
    # Column j of J: e_j for j < 3; e_(j-3) x r for j >= 3.
    cols = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0),
            (0.0, rz, -ry), (-rz, 0.0, rx), (ry, -rx, 0.0))  # fmt: skip
    s00, s01, s02 = S[ci, 0], S[ci, 1], S[ci, 2]
    s11, s12, s22 = S[ci, 3], S[ci, 4], S[ci, 5]
    for j in range(6):
        cx, cy, cz = cols[j]
        tx = s00 * cx + s01 * cy + s02 * cz
        ty = s01 * cx + s11 * cy + s12 * cz
        tz = s02 * cx + s12 * cy + s22 * cz
        for i in range(6):
            ax, ay, az = cols[i]
            block[b, i, j] += scale * (ax * tx + ay * ty + az * tz)


# -- Spring Joints, one run of links at a time --------------------------------------------------
# Run r: links l0 .. l0 + L - 1, child nodes a0 + i, parent nodes b0 + i (runs: (R, 4) uint64,
# unsigned so that the compiled indexing needs no negative-index wrap-around and vectorises).
@njit(inline="always")
def _spring_run(
    U, X, off, lo, hi, k, c, damp_n, damp_c, spring_h, acts, W, E, h, l0, L, a0, b0, first
):
    """The run's springs (links.range_spring_1 on w = x_b - x_a - offset at the end of the
    step) and dampers (links.axial_damper_1 along w at the start of the step, while the
    spring acts): each link's energy into E (m,), and h times its force on b into W (3, m);
    ``first``: also the damper's direction and coefficient and the Hessian blocks h^2 K + h C
    into spring_h, and into acts whether each spring acts at this u (1.0) or rests in its
    dead band (0.0). Returns how many springs' acts differ from what their blocks were made
    with (0 when ``first``): where a spring's law switched since. (The energies are summed
    after, in a fixed order: lane_sum.)"""
    hh = h * h
    switched = 0
    if first:
        for i in range(L):
            li, a, b = l0 + i, a0 + i, b0 + i
            w0x = X[0, b] - X[0, a] - off[0, li]
            w0y = X[1, b] - X[1, a] - off[1, li]
            w0z = X[2, b] - X[2, a] - off[2, li]
            length = math.sqrt(w0x * w0x + w0y * w0y + w0z * w0z)
            inv = 1.0 / max(length, 1e-12)
            nx, ny, nz = w0x * inv, w0y * inv, w0z * inv
            cd = c[li] if spring_acts_1(length, lo[li], hi[li]) else 0.0
            damp_n[0, li], damp_n[1, li], damp_n[2, li], damp_c[li] = nx, ny, nz, cd
            rx, ry, rz = U[0, b] - U[0, a], U[1, b] - U[1, a], U[2, b] - U[2, a]
            wx, wy, wz = w0x + h * rx, w0y + h * ry, w0z + h * rz
            sp = range_spring_1(wx, wy, wz, lo[li], hi[li], k[li])
            dm = axial_damper_1(w0x, w0y, w0z, 0.0, 0.0, 0.0, cd)
            on = spring_acts_1(math.sqrt(wx * wx + wy * wy + wz * wz), lo[li], hi[li])
            acts[li] = 1.0 if on else 0.0
            # (written out: a tuple indexed in a loop is kept in memory, and the loop scalar)
            spring_h[0, li] = hh * sp[4] + h * dm[3]
            spring_h[1, li] = hh * sp[5] + h * dm[4]
            spring_h[2, li] = hh * sp[6] + h * dm[5]
            spring_h[3, li] = hh * sp[7] + h * dm[6]
            spring_h[4, li] = hh * sp[8] + h * dm[7]
            spring_h[5, li] = hh * sp[9] + h * dm[8]
            rate = nx * rx + ny * ry + nz * rz
            along = cd * rate
            E[li] = sp[0] + 0.5 * h * along * rate
            W[0, li] = h * (sp[1] + along * nx)
            W[1, li] = h * (sp[2] + along * ny)
            W[2, li] = h * (sp[3] + along * nz)
    else:
        for i in range(L):
            li, a, b = l0 + i, a0 + i, b0 + i
            rx, ry, rz = U[0, b] - U[0, a], U[1, b] - U[1, a], U[2, b] - U[2, a]
            wx = X[0, b] - X[0, a] - off[0, li] + h * rx
            wy = X[1, b] - X[1, a] - off[1, li] + h * ry
            wz = X[2, b] - X[2, a] - off[2, li] + h * rz
            sp = range_spring_1(wx, wy, wz, lo[li], hi[li], k[li])
            on = spring_acts_1(math.sqrt(wx * wx + wy * wy + wz * wz), lo[li], hi[li])
            switched += (1.0 if on else 0.0) != acts[li]
            nx, ny, nz = damp_n[0, li], damp_n[1, li], damp_n[2, li]
            rate = nx * rx + ny * ry + nz * rz
            along = damp_c[li] * rate
            E[li] = sp[0] + 0.5 * h * along * rate
            W[0, li] = h * (sp[1] + along * nx)
            W[1, li] = h * (sp[2] + along * ny)
            W[2, li] = h * (sp[3] + along * nz)
    return switched


@njit(inline="always")
def _scatter_run(G, W, l0, L, a0, b0, rows):
    """G[:, b] += W[:, l], G[:, a] -= W[:, l] over a run (``rows`` components), as contiguous
    loops (a run with b0 = a0 + 1 overlaps itself: one loop per end keeps them apart)."""
    for d in range(rows):
        for i in range(L):
            G[d, a0 + i] -= W[d, l0 + i]
        for i in range(L):
            G[d, b0 + i] += W[d, l0 + i]


@njit(inline="always")
def _scatter_ends(G, Wa, Wb, l0, L, a0, b0):
    """G[:, a] -= Wa[:, l], G[:, b] += Wb[:, l] over a run, 3 rows: a joint's rotations, where
    b's share (the angular drive's and its anchor's torque) is summed per link first: two
    passes over the run where _scatter_run and a pass of its own took three (the CJ product
    on the paper's mesh 94 -> 84 us, measured)."""
    for d in range(3):
        for i in range(L):
            G[d, a0 + i] -= Wa[d, l0 + i]
        for i in range(L):
            G[d, b0 + i] += Wb[d, l0 + i]


@njit(inline="always")
def _add_run(G, W, l0, L, a0, b0, rows):
    """G[:, a] += W[:, l] and G[:, b] += W[:, l] over a run: a link's block on both ends'
    diagonal."""
    for d in range(rows):
        for i in range(L):
            G[d, a0 + i] += W[d, l0 + i]
        for i in range(L):
            G[d, b0 + i] += W[d, l0 + i]


# -- Configurable Joints, one run at a time ---------------------------------------------------
@njit(inline="always")
def turn_c(R, i, x, y, z):
    """R_i v for rotations stored component-major, R (3, 3, n): from node i's frame to the world."""
    return (
        R[0, 0, i] * x + R[0, 1, i] * y + R[0, 2, i] * z,
        R[1, 0, i] * x + R[1, 1, i] * y + R[1, 2, i] * z,
        R[2, 0, i] * x + R[2, 1, i] * y + R[2, 2, i] * z,
    )


@njit(inline="always")
def turn_back_c(R, i, x, y, z):
    """R_i^T v for rotations stored component-major: from the world into node i's frame."""
    return (
        R[0, 0, i] * x + R[1, 0, i] * y + R[2, 0, i] * z,
        R[0, 1, i] * x + R[1, 1, i] * y + R[2, 1, i] * z,
        R[0, 2, i] * x + R[1, 2, i] * y + R[2, 2, i] * z,
    )


@njit(inline="always")
def _joint_error(U, Ur, x0, R, rho, h, li, a, b, turning):
    """Joint li's anchor error at the end of the step and its rate, in the parent's frame:
    e = R_b^T (x_a - x_b - rho + h v), q = R_b^T v, v = v_a - v_b + rho x w_b (R_b, rho = R_b d0
    at the start of the step)."""
    px, py, pz = rho[0, li], rho[1, li], rho[2, li]
    vx, vy, vz = U[0, a] - U[0, b], U[1, a] - U[1, b], U[2, a] - U[2, b]
    if turning:
        wx, wy, wz = Ur[0, b], Ur[1, b], Ur[2, b]
        vx += py * wz - pz * wy
        vy += pz * wx - px * wz
        vz += px * wy - py * wx
    ex = x0[0, a] - x0[0, b] - px + h * vx
    ey = x0[1, a] - x0[1, b] - py + h * vy
    ez = x0[2, a] - x0[2, b] - pz + h * vz
    if turning:
        lx, ly, lz = turn_back_c(R, b, ex, ey, ez)
        qx, qy, qz = turn_back_c(R, b, vx, vy, vz)
        return lx, ly, lz, qx, qy, qz
    return ex, ey, ez, vx, vy, vz


@njit(inline="always")
def _joint_force(dr, lm, qx, qy, qz, c, cl, h):
    """The linear drive ``dr`` (links.drive_1), the soft limit ``lm`` (links.soft_limit_1), both
    on the local error, and their dampers on the local rate q: (energy, force (3) in the
    parent's frame). The loops call the two laws themselves: called from in here, numba left
    them calls that LLVM could not vectorise (the CJ gradient loop ran scalar, 2.4-2.9x slower)."""
    # dampers: c on every axis, the limit's c_l on the axes beyond the limit
    cx, cy, cz = c + cl * lm[4], c + cl * lm[5], c + cl * lm[6]
    energy = dr[0] + lm[0] + 0.5 * h * (cx * qx * qx + cy * qy * qy + cz * qz * qz)
    return energy, dr[1] + lm[1] + cx * qx, dr[2] + lm[2] + cy * qy, dr[3] + lm[3] + cz * qz


@njit(inline="always")
def _limit_bits(lm, kl, cl):
    """The axes beyond a joint's soft limit (links.soft_limit_1's ``lm``) as bits, where the
    limit has a spring or a damper (a padding slot's has neither: it never changes a block)."""
    return (lm[4] + 2.0 * lm[5] + 4.0 * lm[6]) if kl + cl > 0.0 else 0.0


@kernel
def joint_blocks(u, x0, R, n_rot, joints, work, h):
    """The joints' Hessian blocks at u (a step's first pass): rho = R_b d0, the world block
    joint_h = R_b diag(s) R_b^T with s = h^2 (k + k_l active) + h (c + c_l active) per parent
    axis, joint_ht = h^2 k_s + h c_s, and their shares of the nodes' diagonal blocks. (A
    function of its own, with the rotating and the fixed case as separate loops: inlined into
    ``evaluate`` with a branch per link it ran 2.5x slower.)"""
    d0, jk, jc, ks, cs, limit, kl, cl = joints[2:10]
    jruns = joints[11]
    rho, joint_h, joint_ht = work.rho, work.joint_h, work.joint_ht
    diag, diag_r, diag_x, limit_acts = work.diag, work.diag_r, work.diag_x, work.limit_acts
    n = x0.shape[1]
    U, Ur = nodes_view(u, n), rotations_view(u, n, n_rot)
    hh = h * h
    for r in range(jruns.shape[0]):
        l0, L, a0, b0 = jruns[r, 0], jruns[r, 1], jruns[r, 2], jruns[r, 3]
        if n_rot > 0:
            for i in range(L):
                li, b = l0 + i, b0 + i
                rho[0, li], rho[1, li], rho[2, li] = turn_c(R, b, d0[0, li], d0[1, li], d0[2, li])
            for i in range(L):
                li, a, b = l0 + i, a0 + i, b0 + i
                lx, ly, lz, _, _, _ = _joint_error(U, Ur, x0, R, rho, h, li, a, b, True)
                lm = soft_limit_1(lx, ly, lz, limit[li], kl[li])
                limit_acts[li] = _limit_bits(lm, kl[li], cl[li])
                base, extra = hh * jk[li] + h * jc[li], hh * kl[li] + h * cl[li]
                s0, s1, s2 = base + extra * lm[4], base + extra * lm[5], base + extra * lm[6]
                # R diag(s) R^T, written out (a loop over its entries kept this loop scalar)
                r00, r01, r02 = R[0, 0, b], R[0, 1, b], R[0, 2, b]
                r10, r11, r12 = R[1, 0, b], R[1, 1, b], R[1, 2, b]
                r20, r21, r22 = R[2, 0, b], R[2, 1, b], R[2, 2, b]
                joint_h[0, li] = s0 * r00 * r00 + s1 * r01 * r01 + s2 * r02 * r02
                joint_h[1, li] = s0 * r00 * r10 + s1 * r01 * r11 + s2 * r02 * r12
                joint_h[2, li] = s0 * r00 * r20 + s1 * r01 * r21 + s2 * r02 * r22
                joint_h[3, li] = s0 * r10 * r10 + s1 * r11 * r11 + s2 * r12 * r12
                joint_h[4, li] = s0 * r10 * r20 + s1 * r11 * r21 + s2 * r12 * r22
                joint_h[5, li] = s0 * r20 * r20 + s1 * r21 * r21 + s2 * r22 * r22
            _add_run(diag, joint_h, l0, L, a0, b0, 6)
            for i in range(L):
                li, a, b = l0 + i, a0 + i, b0 + i
                st = hh * ks[li] + h * cs[li]
                joint_ht[li] = st
                px, py, pz = rho[0, li], rho[1, li], rho[2, li]
                _add_cross_sym(diag_r, b, _col_sym(joint_h, li), px, py, pz, 1.0)
                _add_cross(diag_x, b, _col_sym(joint_h, li), px, py, pz, 1.0)
                for e in (0, 3, 5):
                    diag_r[a, e] += st
                    diag_r[b, e] += st
        else:
            for i in range(L):
                li, a, b = l0 + i, a0 + i, b0 + i
                rho[0, li], rho[1, li], rho[2, li] = d0[0, li], d0[1, li], d0[2, li]
                lx, ly, lz, _, _, _ = _joint_error(U, Ur, x0, R, rho, h, li, a, b, False)
                lm = soft_limit_1(lx, ly, lz, limit[li], kl[li])
                limit_acts[li] = _limit_bits(lm, kl[li], cl[li])
                base, extra = hh * jk[li] + h * jc[li], hh * kl[li] + h * cl[li]
                joint_h[0, li], joint_h[1, li], joint_h[2, li] = base + extra * lm[4], 0.0, 0.0
                joint_h[3, li], joint_h[4, li] = base + extra * lm[5], 0.0
                joint_h[5, li] = base + extra * lm[6]
            _add_run(diag, joint_h, l0, L, a0, b0, 6)


# -- the incremental potential ------------------------------------------------------------
@kernel
def evaluate(u, u0, nodes, springs, joints, bodies, contacts, work, grad, first):
    """Phi(u), its gradient into ``grad``; the contacts' blocks and forces into ``work``.

    ``first``: also the step's link blocks and the nodes' diagonal blocks (into ``work``),
    at this u. Tuples (see step._arguments):
      nodes    = (h, n_rot, m, drag, inertia, angular_drag, x0 (3, n), force (3, n),
                  R (3, 3, n_rot): the node rotations, component-major)
      springs  = step.Springs (a, b, offset (3, m), lo, hi, k, c, runs)
      joints   = step.Joints (a, b, d0, k, c, ks, cs, limit, kl, cl, theta0, runs)
      bodies   = (mass (K, 6, 6), force (K, 6))
      contacts = (node, body_a, arm_a, body_b, arm_b, normal, gap, kappa, mu, slip0, lambda,
                  tri, bary): node TRIANGLE puts side A on triangle tri at weights bary
      work     = StepWork (the links' blocks, the nodes' diagonal blocks, the contacts'
                  blocks and forces, scratch, which laws acted: see its fields)
    """
    h, n_rot, m, drag, inertia, angular_drag, x0, force, R = nodes
    damp_n, damp_c, spring_h, rho = work.damp_n, work.damp_c, work.spring_h, work.rho
    diag, diag_r, diag_x = work.diag, work.diag_r, work.diag_x
    contact_s, contact_f = work.contact_s, work.contact_f
    link_w, link_t, link_g = work.link_scratch
    E = work.energy  # a term's energy each: summed by lane_sum, in an order of the source's
    acts, switched, limit_acts = work.acts, work.switched, work.limit_acts
    n = x0.shape[1]
    rot_off = 3 * n
    body_off = 3 * n + 3 * n_rot
    rot_c = rot_off if n_rot > 0 else -1  # contacts turn the nodes where they rotate
    # Inertia, drag and applied forces of the nodes.
    for i in range(n):
        e = 0.0
        for d in range(3):
            j = d * n + i
            dv = u[j] - u0[j]
            e += 0.5 * m[i] * dv * dv + 0.5 * drag[i] * u[j] * u[j] - h * force[d, i] * u[j]
            grad[j] = m[i] * dv + drag[i] * u[j] - h * force[d, i]
        E[i] = e
    energy = lane_sum(E, n)
    for i in range(n_rot):
        e = 0.0
        for d in range(3):
            j = rot_off + d * n_rot + i
            dv = u[j] - u0[j]
            e += 0.5 * inertia[i] * dv * dv + 0.5 * angular_drag[i] * u[j] * u[j]
            grad[j] = inertia[i] * dv + angular_drag[i] * u[j]
        E[i] = e
    energy += lane_sum(E, n_rot)
    if first:
        for i in range(n):
            md = m[i] + drag[i]
            diag[0, i], diag[1, i], diag[2, i] = md, 0.0, 0.0
            diag[3, i], diag[4, i], diag[5, i] = md, 0.0, md
        for i in range(n_rot):
            md = inertia[i] + angular_drag[i]
            diag_r[i, 0], diag_r[i, 1], diag_r[i, 2] = md, 0.0, 0.0
            diag_r[i, 3], diag_r[i, 4], diag_r[i, 5] = md, 0.0, md
        diag_x[:] = 0.0
    body_mass, body_force = bodies
    for b in range(body_mass.shape[0]):
        o = body_off + 6 * b
        for r in range(6):
            s = 0.0
            for c in range(6):
                s += body_mass[b, r, c] * (u[o + c] - u0[o + c])
            grad[o + r] = s - h * body_force[b, r]
            energy += 0.5 * s * (u[o + r] - u0[o + r]) - h * body_force[b, r] * u[o + r]

    # Spring Joints, run by run.
    U, G = nodes_view(u, n), nodes_view(grad, n)
    off, lo, hi, k, c, runs = springs[2], springs[3], springs[4], springs[5], springs[6], springs[7]
    count = 0
    for r in range(runs.shape[0]):
        l0, L, a0, b0 = runs[r, 0], runs[r, 1], runs[r, 2], runs[r, 3]
        count += _spring_run(
            U, x0, off, lo, hi, k, c, damp_n, damp_c, spring_h, acts, link_w, E, h, l0, L, a0,
            b0, first,
        )  # fmt: skip
        _scatter_run(G, link_w, l0, L, a0, b0, 3)
        if first:
            _add_run(diag, spring_h, l0, L, a0, b0, 6)
    energy += lane_sum(E, springs[0].shape[0])

    # Configurable Joints (child a, parent b), run by run: the anchor error e = R_b^T (x_a - x_b)
    # - d0 in the parent's frame, linear drive + soft limit (links.drive_1, soft_limit_1) and
    # their dampers; the angular drive on the relative rotation vector. A run's forces go to
    # scratch (link_w) and then to both ends, as the springs'.
    jk, jc, ks, cs, limit, kl, cl, theta0, jruns = joints[3:]
    Ur, Gr = rotations_view(u, n, n_rot), rotations_view(grad, n, n_rot)
    if first and jruns.shape[0] > 0:
        joint_blocks(u, x0, R, n_rot, joints, work, h)
    for r in range(jruns.shape[0]):
        l0, L, a0, b0 = jruns[r, 0], jruns[r, 1], jruns[r, 2], jruns[r, 3]
        if n_rot > 0:
            for i in range(L):
                li, a, b = l0 + i, a0 + i, b0 + i
                lx, ly, lz, qx, qy, qz = _joint_error(U, Ur, x0, R, rho, h, li, a, b, True)
                dr = drive_1(lx, ly, lz, jk[li])  # the linear drive: 1/2 k |e|^2
                lm = soft_limit_1(lx, ly, lz, limit[li], kl[li])
                count += _limit_bits(lm, kl[li], cl[li]) != limit_acts[li]
                en, fx, fy, fz = _joint_force(dr, lm, qx, qy, qz, jc[li], cl[li], h)
                gx, gy, gz = turn_c(R, b, h * fx, h * fy, h * fz)  # back to the world: R f
                px, py, pz = rho[0, li], rho[1, li], rho[2, li]
                link_w[0, li], link_w[1, li], link_w[2, li] = -gx, -gy, -gz  # +g on a, -g on b
                # angular drive on theta = theta0 + h (w_a - w_b) (world), damper c_s on w_a - w_b
                tx, ty, tz = Ur[0, a] - Ur[0, b], Ur[1, a] - Ur[1, b], Ur[2, a] - Ur[2, b]
                ad = drive_1(
                    theta0[0, li] + h * tx, theta0[1, li] + h * ty, theta0[2, li] + h * tz, ks[li]
                )
                E[li] = en + ad[0] + 0.5 * h * cs[li] * (tx * tx + ty * ty + tz * tz)
                g0 = -h * (ad[1] + cs[li] * tx)  # +g' on a, -g' on b
                g1 = -h * (ad[2] + cs[li] * ty)
                g2 = -h * (ad[3] + cs[li] * tz)
                link_g[0, li], link_g[1, li], link_g[2, li] = g0, g1, g2
                # b's rotation: its share of the angular drive and, as the parent's rotation
                # moves its anchor (d(rho x w)/dw = [rho]x, J^T g = g x rho), g x rho
                link_t[0, li] = gy * pz - gz * py + g0
                link_t[1, li] = gz * px - gx * pz + g1
                link_t[2, li] = gx * py - gy * px + g2
            _scatter_run(G, link_w, l0, L, a0, b0, 3)
            _scatter_ends(Gr, link_g, link_t, l0, L, a0, b0)
        else:
            for i in range(L):
                li, a, b = l0 + i, a0 + i, b0 + i
                lx, ly, lz, qx, qy, qz = _joint_error(U, Ur, x0, R, rho, h, li, a, b, False)
                dr = drive_1(lx, ly, lz, jk[li])  # the linear drive: 1/2 k |e|^2
                lm = soft_limit_1(lx, ly, lz, limit[li], kl[li])
                count += _limit_bits(lm, kl[li], cl[li]) != limit_acts[li]
                en, fx, fy, fz = _joint_force(dr, lm, qx, qy, qz, jc[li], cl[li], h)
                E[li] = en
                link_w[0, li], link_w[1, li], link_w[2, li] = -h * fx, -h * fy, -h * fz
            _scatter_run(G, link_w, l0, L, a0, b0, 3)
    energy += lane_sum(E, joints[0].shape[0])
    switched[0] = count

    # Contacts: point contacts, then triangle contacts.
    c_node, c_body_a, c_arm_a, c_body_b, c_arm_b, c_normal, c_gap, c_kappa, c_mu = contacts[:9]
    c_slip0, c_lambda, tri, bary = contacts[9:]
    split = triangle_start(c_node)
    for ci in range(split):
        motion = contact_motion(
            u, n, h, body_off, rot_c, ci, c_node, c_body_a, c_arm_a, c_body_b, c_arm_b,
            c_normal, c_gap,
        )  # fmt: skip
        law = _contact_law(ci, c_kappa, c_mu, c_lambda, c_normal, c_slip0, motion)
        energy += law[0]
        _store_contact(contact_s, contact_f, ci, law)
        _add_point_contact(
            grad, n, body_off, rot_c, ci, c_node, c_body_a, c_arm_a, c_body_b, c_arm_b,
            law[1], law[2], law[3], h,
        )  # fmt: skip
    for ci in range(split, c_node.shape[0]):
        motion = triangle_motion(
            u, n, h, body_off, ci, tri, bary, c_body_b, c_arm_b, c_normal, c_gap
        )
        law = _contact_law(ci, c_kappa, c_mu, c_lambda, c_normal, c_slip0, motion)
        energy += law[0]
        _store_contact(contact_s, contact_f, ci, law)
        _add_triangle_contact(
            grad, n, body_off, ci, tri, bary, c_body_b, c_arm_b, law[1], law[2], law[3], h
        )
    return energy


@kernel
def hess_mul(p, out, nodes, springs, joints, bodies, contacts, work):
    """out = H p, for the blocks that ``evaluate`` left in ``work`` (a fixed unknown's entry
    is whatever it is: the preconditioner's zero there keeps it out of every solve)."""
    _hess_mul(p, out, nodes, springs, joints, bodies, contacts, work, p, 0.0, False)


@kernel
def next_hess_mul(q, z, beta, out, nodes, springs, joints, bodies, contacts, work):
    """CG's next direction q = z + beta q, then out = H q: the update in the product's
    first pass over the unknowns rather than a pass of its own (the same bits)."""
    _hess_mul(q, out, nodes, springs, joints, bodies, contacts, work, z, beta, True)


@njit(inline="always")
def _hess_mul(p, out, nodes, springs, joints, bodies, contacts, work, z, beta, update):
    h, n_rot, m, drag, inertia, angular_drag, x0 = nodes[:7]
    rho, joint_h, joint_ht = work.rho, work.joint_h, work.joint_ht
    contact_s, spring_h = work.contact_s, work.spring_h
    link_w, link_t, link_g = work.link_scratch
    n = x0.shape[1]
    rot_off = 3 * n
    body_off = 3 * n + 3 * n_rot
    rot_c = rot_off if n_rot > 0 else -1  # contacts turn the nodes where they rotate
    if update:  # (a loop of each kind: a branch inside one kept it scalar)
        for d in range(3):
            for i in range(n):
                j = d * n + i
                p[j] = z[j] + beta * p[j]
                out[j] = (m[i] + drag[i]) * p[j]
        for d in range(3):
            for i in range(n_rot):
                j = rot_off + d * n_rot + i
                p[j] = z[j] + beta * p[j]
                out[j] = (inertia[i] + angular_drag[i]) * p[j]
        for j in range(body_off, p.shape[0]):
            p[j] = z[j] + beta * p[j]
    else:
        for d in range(3):
            for i in range(n):
                out[d * n + i] = (m[i] + drag[i]) * p[d * n + i]
        for d in range(3):
            for i in range(n_rot):
                j = rot_off + d * n_rot + i
                out[j] = (inertia[i] + angular_drag[i]) * p[j]
    body_mass = bodies[0]
    for b in range(body_mass.shape[0]):
        o = body_off + 6 * b
        for r in range(6):
            s = 0.0
            for c in range(6):
                s += body_mass[b, r, c] * p[o + c]
            out[o + r] = s
    P, Q = nodes_view(p, n), nodes_view(out, n)
    runs = springs[7]
    S, W = spring_h, link_w
    for r in range(runs.shape[0]):
        l0, L, a0, b0 = runs[r, 0], runs[r, 1], runs[r, 2], runs[r, 3]
        for i in range(L):
            li, a, b = l0 + i, a0 + i, b0 + i
            px, py, pz = P[0, b] - P[0, a], P[1, b] - P[1, a], P[2, b] - P[2, a]
            W[0, li] = S[0, li] * px + S[1, li] * py + S[2, li] * pz
            W[1, li] = S[1, li] * px + S[3, li] * py + S[4, li] * pz
            W[2, li] = S[2, li] * px + S[4, li] * py + S[5, li] * pz
        _scatter_run(Q, W, l0, L, a0, b0, 3)
    # Configurable Joints, run by run: the anchor error's rate v = p_a - p_b + rho x w_b,
    # t = S v on a (and -t on b, and rho x t on b's rotation), the angular drive on w_a - w_b.
    # (Two loops, not a branch on n_rot per link: the branch kept the loop scalar, 2x slower.)
    Pr, Or = rotations_view(p, n, n_rot), rotations_view(out, n, n_rot)
    jruns = joints[11]
    for r in range(jruns.shape[0]):
        l0, L, a0, b0 = jruns[r, 0], jruns[r, 1], jruns[r, 2], jruns[r, 3]
        if n_rot > 0:
            for i in range(L):
                li, a, b = l0 + i, a0 + i, b0 + i
                px, py, pz = rho[0, li], rho[1, li], rho[2, li]
                vx = P[0, a] - P[0, b] + py * Pr[2, b] - pz * Pr[1, b]
                vy = P[1, a] - P[1, b] + pz * Pr[0, b] - px * Pr[2, b]
                vz = P[2, a] - P[2, b] + px * Pr[1, b] - py * Pr[0, b]
                t = _mul_sym(_col_sym(joint_h, li), vx, vy, vz)
                W[0, li], W[1, li], W[2, li] = -t[0], -t[1], -t[2]
                st = joint_ht[li]
                g0 = st * (Pr[0, b] - Pr[0, a])
                g1 = st * (Pr[1, b] - Pr[1, a])
                g2 = st * (Pr[2, b] - Pr[2, a])
                link_g[0, li], link_g[1, li], link_g[2, li] = g0, g1, g2
                # b's rotation: rho x t and the angular drive's st (w_b - w_a), per link
                link_t[0, li] = t[1] * pz - t[2] * py + g0
                link_t[1, li] = t[2] * px - t[0] * pz + g1
                link_t[2, li] = t[0] * py - t[1] * px + g2
            _scatter_run(Q, W, l0, L, a0, b0, 3)  # +t on a, -t on b
            _scatter_ends(Or, link_g, link_t, l0, L, a0, b0)  # a's: st (w_a - w_b)
        else:
            for i in range(L):
                li, a, b = l0 + i, a0 + i, b0 + i
                t = _mul_sym(
                    _col_sym(joint_h, li), P[0, a] - P[0, b], P[1, a] - P[1, b], P[2, a] - P[2, b]
                )
                W[0, li], W[1, li], W[2, li] = -t[0], -t[1], -t[2]
            _scatter_run(Q, W, l0, L, a0, b0, 3)
    hh = h * h
    c_node, c_body_a, c_arm_a, c_body_b, c_arm_b = contacts[:5]
    tri, bary = contacts[11], contacts[12]
    split = triangle_start(c_node)
    for ci in range(split):
        ua = point_velocity(p, n, body_off, rot_c, c_node[ci], c_body_a[ci], c_arm_a, ci)
        ub = point_velocity(p, n, body_off, rot_c, WORLD, c_body_b[ci], c_arm_b, ci)
        t = _mul_sym(_row_sym(contact_s, ci), ua[0] - ub[0], ua[1] - ub[1], ua[2] - ub[2])
        _add_point_contact(
            out, n, body_off, rot_c, ci, c_node, c_body_a, c_arm_a, c_body_b, c_arm_b,
            hh * t[0], hh * t[1], hh * t[2], 1.0,
        )  # fmt: skip
    for ci in range(split, c_node.shape[0]):
        ua = triangle_velocity(p, n, tri, bary, ci)
        ub = point_velocity(p, n, body_off, -1, WORLD, c_body_b[ci], c_arm_b, ci)
        t = _mul_sym(_row_sym(contact_s, ci), ua[0] - ub[0], ua[1] - ub[1], ua[2] - ub[2])
        _add_triangle_contact(
            out, n, body_off, ci, tri, bary, c_body_b, c_arm_b, hh * t[0], hh * t[1], hh * t[2],
            1.0,
        )  # fmt: skip


@njit(inline="always")
def _sym_inverse_column(S, out, i):
    """Inverse of the symmetric 3x3 block in column i of S (6, n), into out[:, i]."""
    a, b, c, d, e, f = S[0, i], S[1, i], S[2, i], S[3, i], S[4, i], S[5, i]
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    det = a * c00 + b * c01 + c * c02
    inv = 1.0 / det if det != 0.0 else 0.0
    out[0, i], out[1, i], out[2, i] = c00 * inv, c01 * inv, c02 * inv
    out[3, i] = (a * f - c * c) * inv
    out[4, i] = (b * c - a * e) * inv
    out[5, i] = (a * d - b * b) * inv


@kernel
def _sym_inverse_columns(S, out):
    """Inverse of each symmetric 3x3 block, stored as the columns of S (6, n), into ``out``."""
    for i in range(S.shape[1]):
        _sym_inverse_column(S, out, i)


@kernel
def _invert_block(blocks, b, out):
    """out[b] = blocks[b]^-1 for a 6x6 block (Gauss-Jordan with partial pivoting; blocks[b]
    is overwritten)."""
    a = blocks
    for i in range(6):
        for j in range(6):
            out[b, i, j] = 1.0 if i == j else 0.0
    for c in range(6):
        p = c
        for r in range(c + 1, 6):
            if abs(a[b, r, c]) > abs(a[b, p, c]):
                p = r
        if p != c:
            for j in range(6):
                a[b, c, j], a[b, p, j] = a[b, p, j], a[b, c, j]
                out[b, c, j], out[b, p, j] = out[b, p, j], out[b, c, j]
        inv = 1.0 / a[b, c, c]
        for j in range(6):
            a[b, c, j] *= inv
            out[b, c, j] *= inv
        for r in range(6):
            f = a[b, r, c]
            if r != c and f != 0.0:
                for j in range(6):
                    a[b, r, j] -= f * a[b, c, j]
                    out[b, r, j] -= f * out[b, c, j]


@njit(inline="always")
def _contact_nodes(contacts, ci):
    """The nodes whose diagonal blocks contact ci adds to: (count, node, node, node)."""
    i = contacts[0][ci]
    if i >= 0:
        return 1, i, -1, -1
    if i == TRIANGLE:
        tri = contacts[11]
        return 3, tri[ci, 0], tri[ci, 1], tri[ci, 2]
    return 0, -1, -1, -1


@njit(inline="always")
def _rotation_blocks_1(i, rot_blocks, cross, diag_r, diag_x):
    """Rotating node i's rotation block and translation-rotation block, the links' alone."""
    for e in range(6):
        rot_blocks[i, e] = diag_r[i, e]
    for p in range(3):
        for q in range(3):
            cross[i, p, q] = diag_x[i, p, q]


@njit(inline="always")
def _zero_if_fixed(node_inv, free, i):
    """A fixed node's inverse block zero: no solve moves it."""
    if not free[i]:
        for e in range(6):
            node_inv[e, i] = 0.0


@kernel
def preconditioner(h, n_rot, bodies, contacts, work, free, buf, whole):
    """Inverses of the Hessian's diagonal blocks, into ``buf`` (a Scratch): 3x3 per node
    (node_inv), or where nodes rotate 6x6 per node, its translation and rotation together
    (node_inv and coupled_inv, see _coupled_inverse); 6x6 per body (body_inv). Zero for the
    fixed unknowns: no solve moves them.

    ``whole``: every node's. Otherwise only the nodes of the step's contacts (and the
    bodies): the others' blocks are the links' alone, unchanged since the last whole set-up
    as long as the links' blocks are (solve_step keeps to that). The same bits either way; on
    the paper's CJ mesh 93 us for every node against 13 for the ~170 under the cube."""
    diag, diag_r, contact_s = work.diag, work.diag_r, work.contact_s
    diag_x = work.diag_x
    n = diag.shape[1]
    scratch, node_inv, body_inv, coupled_inv = buf.diag, buf.node_inv, buf.body_inv, buf.coupled_inv
    rot_blocks, cross = buf.rot_blocks, buf.cross
    n_contacts = contacts[0].shape[0]
    if whole:
        for e in range(6):
            for i in range(n):
                scratch[e, i] = diag[e, i]
        for i in range(n_rot):
            _rotation_blocks_1(i, rot_blocks, cross, diag_r, diag_x)
    else:  # the contacts' nodes back to their links' blocks
        for ci in range(n_contacts):
            k, i0, i1, i2 = _contact_nodes(contacts, ci)
            for t in range(k):
                i = i0 if t == 0 else (i1 if t == 1 else i2)
                for e in range(6):
                    scratch[e, i] = diag[e, i]
                if n_rot > 0:
                    _rotation_blocks_1(i, rot_blocks, cross, diag_r, diag_x)
    body_off = 3 * n + 3 * n_rot
    hh = h * h
    blocks, body_mass = buf.blocks, bodies[0]
    for b in range(body_mass.shape[0]):
        for i in range(6):
            for j in range(6):
                blocks[b, i, j] = body_mass[b, i, j]
    c_node, c_body_a, c_arm_a, c_body_b = contacts[0], contacts[1], contacts[2], contacts[3]
    c_arm_b, tri, bary = contacts[4], contacts[11], contacts[12]
    for ci in range(n_contacts):
        i = c_node[ci]
        if i >= 0:
            for e in range(6):
                scratch[e, i] += hh * contact_s[ci, e]
        elif i == TRIANGLE:  # the diagonal blocks w_k^2 S of the triangle's nodes
            for k in range(3):
                w2 = hh * bary[ci, k] * bary[ci, k]
                for e in range(6):
                    scratch[e, tri[ci, k]] += w2 * contact_s[ci, e]
        elif c_body_a[ci] >= 0:
            _add_body_block(blocks, c_body_a[ci], c_arm_a, ci, contact_s, hh)
        if c_body_b[ci] >= 0:
            _add_body_block(blocks, c_body_b[ci], c_arm_b, ci, contact_s, hh)
    if n_rot > 0:
        # A rotating node's translation and rotation, one 6x6 block: its joints' anchors and
        # its contacts (on the sphere's surface) couple the two strongly (a link's anchor
        # sits a spacing away), and two 3x3 blocks left CG 2x the iterations (measured).
        for ci in range(n_contacts):
            i = c_node[ci]
            if i >= 0:
                a = c_arm_a
                s = _row_sym(contact_s, ci)
                _add_cross_sym(rot_blocks, i, s, a[ci, 0], a[ci, 1], a[ci, 2], hh)
                _add_cross(cross, i, s, a[ci, 0], a[ci, 1], a[ci, 2], hh)
    if whole:
        if n_rot == 0:
            _sym_inverse_columns(scratch, node_inv)
            for i in range(n):
                _zero_if_fixed(node_inv, free, i)
        else:
            w, sym = buf.w, buf.sym
            _coupled_inverse(scratch, rot_blocks, cross, free, node_inv, coupled_inv, w, sym)
    else:
        for ci in range(n_contacts):
            k, i0, i1, i2 = _contact_nodes(contacts, ci)
            for t in range(k):
                i = i0 if t == 0 else (i1 if t == 1 else i2)
                if n_rot == 0:
                    _sym_inverse_column(scratch, node_inv, i)
                    _zero_if_fixed(node_inv, free, i)
                else:
                    _coupled_inverse_1(
                        i, n, scratch, rot_blocks, cross, free, node_inv, coupled_inv, buf.w,
                        buf.sym,
                    )  # fmt: skip
    for b in range(blocks.shape[0]):
        if free[body_off + 6 * b]:
            _invert_block(blocks, b, body_inv)
        else:
            for i in range(6):
                for j in range(6):
                    body_inv[b, i, j] = 0.0
    return body_off


@kernel
def precondition(r, z, n, n_rot, node_inv, body_inv, coupled_inv):
    """z = P^-1 r (fixed entries 0, as P^-1 is there); returns max |z| [m/s]."""
    R, Z, S = nodes_view(r, n), nodes_view(z, n), node_inv
    if n_rot == 0:
        for i in range(n):
            rx, ry, rz = R[0, i], R[1, i], R[2, i]
            zx = S[0, i] * rx + S[1, i] * ry + S[2, i] * rz
            zy = S[1, i] * rx + S[3, i] * ry + S[4, i] * rz
            zz = S[2, i] * rx + S[4, i] * ry + S[5, i] * rz
            Z[0, i], Z[1, i], Z[2, i] = zx, zy, zz
    else:  # translation and rotation together: z_r = S^-1 (r_r - W^T r_t), z_t = A^-1 r_t - W z_r
        A, C = node_inv, coupled_inv
        for i in range(n):
            t0, t1, t2 = r[i], r[n + i], r[2 * n + i]
            q0 = r[3 * n + i] - (C[0, i] * t0 + C[3, i] * t1 + C[6, i] * t2)
            q1 = r[4 * n + i] - (C[1, i] * t0 + C[4, i] * t1 + C[7, i] * t2)
            q2 = r[5 * n + i] - (C[2, i] * t0 + C[5, i] * t1 + C[8, i] * t2)
            w0 = C[9, i] * q0 + C[10, i] * q1 + C[11, i] * q2
            w1 = C[10, i] * q0 + C[12, i] * q1 + C[13, i] * q2
            w2 = C[11, i] * q0 + C[13, i] * q1 + C[14, i] * q2
            y0 = A[0, i] * t0 + A[1, i] * t1 + A[2, i] * t2
            y1 = A[1, i] * t0 + A[3, i] * t1 + A[4, i] * t2
            y2 = A[2, i] * t0 + A[4, i] * t1 + A[5, i] * t2
            y0 -= C[0, i] * w0 + C[1, i] * w1 + C[2, i] * w2
            y1 -= C[3, i] * w0 + C[4, i] * w1 + C[5, i] * w2
            y2 -= C[6, i] * w0 + C[7, i] * w1 + C[8, i] * w2
            z[i], z[n + i], z[2 * n + i] = y0, y1, y2
            z[3 * n + i], z[4 * n + i], z[5 * n + i] = w0, w1, w2
    o = 3 * n + 3 * n_rot
    out = max_abs(z, o)  # the nodes' entries, in a pass of its own (see max_abs)
    for b in range(body_inv.shape[0]):
        for i in range(6):
            s = 0.0
            for j in range(6):
                s += body_inv[b, i, j] * r[o + 6 * b + j]
            z[o + 6 * b + i] = s
            out = max(out, abs(s))
    return out


@kernel
def cg_update(alpha, q, hp, d, r, z, n, n_rot, node_inv, body_inv, coupled_inv):
    """One CG iteration's vector work in one pass: d += alpha q, r -= alpha H q, z = P^-1 r.
    Returns (max |z| [m/s], r . z)."""
    for j in range(d.shape[0]):
        d[j] += alpha * q[j]
        r[j] -= alpha * hp[j]
    out = precondition(r, z, n, n_rot, node_inv, body_inv, coupled_inv)
    return out, dot(r, z)


@kernel
def change(u, u0, free):
    """max |u_j - u0_j| over the free unknowns: how much the step changes the velocities."""
    out = 0.0
    for j in range(u.shape[0]):
        if free[j]:
            out = max(out, abs(u[j] - u0[j]))
    return out


@kernel
def max_abs(a, n):
    """max |a[0..n-1]| in eight lanes. A max is exact, so any order gives the same bits; eight
    independent lanes run at vector speed where one running max inside a loop that does
    other work did not (the block-Jacobi application on 2,601 nodes 7.9 -> 5.1 us with the
    max in a pass of its own, measured). A NaN is passed over, as Python's max passes it."""
    m = n - n % 8
    o0 = o1 = o2 = o3 = o4 = o5 = o6 = o7 = 0.0
    for j in range(0, m, 8):
        v = abs(a[j])
        o0 = v if v > o0 else o0
        v = abs(a[j + 1])
        o1 = v if v > o1 else o1
        v = abs(a[j + 2])
        o2 = v if v > o2 else o2
        v = abs(a[j + 3])
        o3 = v if v > o3 else o3
        v = abs(a[j + 4])
        o4 = v if v > o4 else o4
        v = abs(a[j + 5])
        o5 = v if v > o5 else o5
        v = abs(a[j + 6])
        o6 = v if v > o6 else o6
        v = abs(a[j + 7])
        o7 = v if v > o7 else o7
    for j in range(m, n):
        v = abs(a[j])
        o0 = v if v > o0 else o0
    return max(max(max(o0, o1), max(o2, o3)), max(max(o4, o5), max(o6, o7)))


@kernel
def lane_sum(a, n):
    """a[0] + ... + a[n-1] in eight lanes, summed in a fixed order: the order is the
    source's, not the compiler's (FLAGS has no ``reassoc``), and the independent lanes still
    run at vector speed."""
    m = n - n % 8
    s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = 0.0
    for j in range(0, m, 8):
        s0 += a[j]
        s1 += a[j + 1]
        s2 += a[j + 2]
        s3 += a[j + 3]
        s4 += a[j + 4]
        s5 += a[j + 5]
        s6 += a[j + 6]
        s7 += a[j + 7]
    s = ((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7))
    for j in range(m, n):
        s += a[j]
    return s


@kernel
def dot(a, b):
    """a . b in eight lanes summed in a fixed order (as lane_sum)."""
    n = a.shape[0]
    m = n - n % 8
    s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = 0.0
    for j in range(0, m, 8):
        s0 += a[j] * b[j]
        s1 += a[j + 1] * b[j + 1]
        s2 += a[j + 2] * b[j + 2]
        s3 += a[j + 3] * b[j + 3]
        s4 += a[j + 4] * b[j + 4]
        s5 += a[j + 5] * b[j + 5]
        s6 += a[j + 6] * b[j + 6]
        s7 += a[j + 7] * b[j + 7]
    s = ((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7))
    for j in range(m, n):
        s += a[j] * b[j]
    return s


@njit(inline="always")
def with_contacts(work, contact_s, contact_f):
    """A StepWork of ``work``'s link arrays and these contacts' blocks and forces: from
    step.Work (which has every field but the contacts') for a step, from a StepWork for
    its trial point."""
    return StepWork(
        work.damp_n, work.damp_c, work.spring_h, work.rho, work.joint_h, work.joint_ht,
        work.diag, work.diag_r, work.diag_x, contact_s, contact_f, work.link_scratch,
        work.energy, work.acts, work.limit_acts, work.switched,
    )  # fmt: skip


@kernel
def solve_step(
    u, u0, free, inv_mass, nodes, springs, joints, bodies, contacts, work, settings, stats, buf
):
    """Minimise Phi from the guess ``u`` (fixed entries already set); ``u`` holds the answer.

    settings = (tol [m/s], rtol, max_newton, max_cg, the last step's Newton iterations);
    stats[:] = Newton iterations, CG iterations, converged (1/0), final residual [m/s];
    buf: the work arrays (a Scratch of these sizes).
    """
    tol, rtol, max_newton, max_cg, last_newton = settings
    h, n_rot = nodes[0], nodes[1]
    n_nodes = nodes[6].shape[1]
    n = u.shape[0]
    n_contacts = contacts[0].shape[0]
    n_springs = springs[0].shape[0]
    grad, grad_t = buf.grad, buf.grad_t
    contact_s, contact_f = work.contact_s, work.contact_f
    cs_t, cf_t = buf.contact_s[:n_contacts], buf.contact_f[:n_contacts]
    work_t = with_contacts(work, cs_t, cf_t)  # the trial point's contacts go to cs_t, cf_t
    d, r, z, q, hp, ut = buf.d, buf.r, buf.z, buf.q, buf.hp, buf.ut
    inverses = (buf.node_inv, buf.body_inv, buf.coupled_inv)

    energy = evaluate(u, u0, nodes, springs, joints, bodies, contacts, work, grad, True)
    whole = True  # the links' blocks are new: the preconditioner's set-up of every node
    newton = cg_total = 0
    res_before = np.inf
    # How far each Newton step's CG goes, as a fraction eta of the residual: Eisenstat and
    # Walker's choice 2 (1996), eta = 0.9 (res / res_before)^2 in [1e-4, 0.1]. Where Newton
    # converges fast, eta is small and CG solves well; where a contact or a limit switches
    # between iterates (the last step needed more than two), solving the linear model to
    # 1e-4 is wasted: CG iterations per step on the paper's CJ mesh 49.3 -> 32.7, SJ 21.2 -> 19.8.
    eta = 1e-4 if last_newton <= 2 else 1e-2
    while True:
        # The residual as a velocity error: the block-Jacobi correction z = P^-1 (-grad) [m/s]
        # (grad / m would overstate it by the contact stiffness at a touching node).
        preconditioner(h, n_rot, bodies, contacts, work, free, buf, whole)
        whole = False  # from now on only the contacts' nodes change, until blocks are made
        for j in range(n):
            d[j] = 0.0
            r[j] = -grad[j] if free[j] else 0.0
        res = precondition(r, z, n_nodes, n_rot, *inverses)
        limit = max(tol, rtol * change(u, u0, free)) if rtol > 0.0 else tol  # a pass saved
        if res <= limit or newton >= max_newton:
            break
        if (res > 0.25 * res_before and n_springs > 0) or work.switched[0] > 0:
            # Slow where springs turn (their blocks follow their direction), or a link's
            # law switched since its block was made (a spring in or out of its dead band, a
            # joint's axis across its soft limit): Newton's own blocks at this iterate
            # restore the fast convergence. Otherwise a joint's block is the same at every
            # iterate (its error is linear in u within a step): remaking it, 0.73 times a
            # step on the paper's CJ mesh at 411 us a pass, bought nothing. The switch alone,
            # not a refresh at every iterate: that took the SJ bed's landing from 1,403 to
            # 989 us a step but cost 5-11 % at rest (docs/msd.md).
            energy = evaluate(u, u0, nodes, springs, joints, bodies, contacts, work, grad, True)
            preconditioner(h, n_rot, bodies, contacts, work, free, buf, True)
            for j in range(n):
                r[j] = -grad[j] if free[j] else 0.0
            res = precondition(r, z, n_nodes, n_rot, *inverses)
        if newton > 0:
            eta = min(0.1, max(1e-4, 0.9 * (res / res_before) ** 2))
        res_before = res
        newton += 1
        # PCG on H d = -grad, to eta times the residual, or 0.6 of the limit: closer to the
        # limit than that and steps would need a Newton iteration more (0.8: 1.49 against
        # 1.47 a step on the paper's SJ bed); 0.3 cost 6 % more CG iterations (SJ and CJ).
        for j in range(n):
            q[j] = z[j]
        rz = dot(r, z)
        target = max(eta * res, 0.6 * limit)
        beta = 0.0
        for it in range(max_cg):
            cg_total += 1
            if it == 0:
                hess_mul(q, hp, nodes, springs, joints, bodies, contacts, work)
            else:  # q = z + beta q, in the product's first pass
                next_hess_mul(q, z, beta, hp, nodes, springs, joints, bodies, contacts, work)
            qhq = dot(q, hp)
            if qhq <= 0.0:
                break
            alpha = rz / qhq
            worst, rz_new = cg_update(alpha, q, hp, d, r, z, n_nodes, n_rot, *inverses)
            if worst <= target:
                break
            beta = rz_new / rz
            rz = rz_new
        # Armijo backtracking on Phi: it never rises, whatever the springs do.
        slope = dot(grad, d)
        if slope >= 0.0:  # not a descent direction (CG broke down): the gradient's, scaled
            for j in range(n):
                d[j] = -grad[j] * inv_mass[j] if free[j] else 0.0
            slope = dot(grad, d)
        step = 1.0
        accepted = False
        e_t = energy
        for _ in range(30):
            for j in range(n):
                ut[j] = u[j] + step * d[j]
            e_t = evaluate(ut, u0, nodes, springs, joints, bodies, contacts, work_t, grad_t, False)
            if e_t <= energy + 1e-4 * step * slope:
                accepted = True
                break
            # Within Phi's round-off (a sum of terms of both signs) the energy cannot tell:
            # the slope can. Still descending at the trial point: no overshoot, accept.
            if e_t - energy <= 1e-12 * (abs(energy) + 1.0) and dot(grad_t, d) < 0.0:
                accepted = True
                break
            step *= 0.5
        if not accepted:
            break
        for j in range(n):
            u[j] = ut[j]
        energy = e_t
        grad, grad_t = grad_t, grad
        for c in range(n_contacts):
            for e in range(6):
                contact_s[c, e] = cs_t[c, e]
            for e in range(3):
                contact_f[c, e] = cf_t[c, e]
    stats[0] = newton
    stats[1] = cg_total
    stats[2] = 1.0 if res <= limit else 0.0
    stats[3] = res


# -- orientations -----------------------------------------------------------------------------
@kernel
def quat_matrices(q, out):
    """Rotation matrices of unit quaternions (w, x, y, z), in the kernels' hot loop (scipy's
    Rotation does the same outside it; tests hold the two together)."""
    for i in range(q.shape[0]):
        w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        out[i, 0, 0] = 1 - 2 * (y * y + z * z)
        out[i, 0, 1] = 2 * (x * y - w * z)
        out[i, 0, 2] = 2 * (x * z + w * y)
        out[i, 1, 0] = 2 * (x * y + w * z)
        out[i, 1, 1] = 1 - 2 * (x * x + z * z)
        out[i, 1, 2] = 2 * (y * z - w * x)
        out[i, 2, 0] = 2 * (x * z - w * y)
        out[i, 2, 1] = 2 * (y * z + w * x)
        out[i, 2, 2] = 1 - 2 * (x * x + y * y)


@njit(inline="always")
def rotate_by(ax, ay, az, vx, vy, vz):
    """v turned by the rotation vector a (Rodrigues' formula; scipy's Rotation.apply does the
    same outside the kernels, and the tests hold the two together)."""
    angle = math.sqrt(ax * ax + ay * ay + az * az)
    if angle < 1e-300:
        return vx, vy, vz
    kx, ky, kz = ax / angle, ay / angle, az / angle
    c, s = math.cos(angle), math.sin(angle)
    dot_kv = kx * vx + ky * vy + kz * vz
    cx, cy, cz = ky * vz - kz * vy, kz * vx - kx * vz, kx * vy - ky * vx
    return (
        vx * c + cx * s + kx * dot_kv * (1 - c),
        vy * c + cy * s + ky * dot_kv * (1 - c),
        vz * c + cz * s + kz * dot_kv * (1 - c),
    )


@kernel
def rotate_vectors(a, v, out):
    """out[i] = v[i] turned by the rotation vector a[i] (for tests and callers outside)."""
    for i in range(v.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = rotate_by(
            a[i, 0], a[i, 1], a[i, 2], v[i, 0], v[i, 1], v[i, 2]
        )


@kernel
def integrate_rotations(q, w, h):
    """q <- exp(h w) q for each unit quaternion (w, x, y, z) and world angular velocity."""
    for i in range(q.shape[0]):
        ax, ay, az = h * w[i, 0], h * w[i, 1], h * w[i, 2]
        angle = math.sqrt(ax * ax + ay * ay + az * az)
        if angle < 1e-300:
            continue
        s = math.sin(0.5 * angle) / angle
        dw, dx, dy, dz = math.cos(0.5 * angle), s * ax, s * ay, s * az
        qw, qx, qy, qz = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        nw = dw * qw - dx * qx - dy * qy - dz * qz
        nx = dw * qx + dx * qw + dy * qz - dz * qy
        ny = dw * qy - dx * qz + dy * qw + dz * qx
        nz = dw * qz + dx * qy - dy * qx + dz * qw
        norm = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        q[i, 0], q[i, 1], q[i, 2], q[i, 3] = nw / norm, nx / norm, ny / norm, nz / norm


@njit(inline="always")
def _product(pw, px, py, pz, rw, rx, ry, rz):
    """The unit quaternion p r, its w made >= 0 (the same turn, the short way)."""
    tw = pw * rw - px * rx - py * ry - pz * rz
    tx = pw * rx + px * rw + py * rz - pz * ry
    ty = pw * ry - px * rz + py * rw + pz * rx
    tz = pw * rz + px * ry - py * rx + pz * rw
    if tw < 0.0:
        return -tw, -tx, -ty, -tz
    return tw, tx, ty, tz


@njit(inline="always")
def _angle_over_sine(tw, s2):
    """angle / sin(angle / 2) of a unit quaternion (w = tw >= 0, |v|^2 = s2), so that its
    rotation vector is this times v; without atan2, which LLVM computes for every element
    of a loop even behind a branch (29 ns a link, most of a Configurable Joint step's
    set-up on small meshes) and which keeps the loop scalar.

    tan(angle / 4) = |v| / (1 + w); two half-angle steps, t' = t / (1 + sqrt(1 + t^2)),
    bring it to x = tan(angle / 16) <= tan(pi / 16), where atan(x) / x is summed as its
    series to x^24 (the next term is below 1e-18). No division by |v|: exact at 0 too."""
    d0 = 1.0 + tw
    y2 = s2 / (d0 * d0)  # tan(angle / 4)^2 <= 1
    d1 = 1.0 + math.sqrt(1.0 + y2)
    z2 = y2 / (d1 * d1)  # tan(angle / 8)^2
    d2 = 1.0 + math.sqrt(1.0 + z2)
    x2 = z2 / (d2 * d2)  # tan(angle / 16)^2 <= 0.0396
    # atan(x) / x = sum (-x^2)^k / (2k + 1), k <= 12, by Horner's rule in x^4 (two chains)
    x4 = x2 * x2
    even = 1.0 + x4 * (
        1 / 5 + x4 * (1 / 9 + x4 * (1 / 13 + x4 * (1 / 17 + x4 * (1 / 21 + x4 / 25))))
    )
    odd = 1 / 3 + x4 * (1 / 7 + x4 * (1 / 11 + x4 * (1 / 15 + x4 * (1 / 19 + x4 / 23))))
    return 16.0 * (even - x2 * odd) / (d0 * d1 * d2)


@njit(inline="always")
def turn_between(pw, px, py, pz, rw, rx, ry, rz):
    """The rotation vector of the unit quaternion p r (w, x, y, z each), the angle in
    [0, pi]."""
    tw, tx, ty, tz = _product(pw, px, py, pz, rw, rx, ry, rz)
    f = _angle_over_sine(tw, tx * tx + ty * ty + tz * tz)
    return f * tx, f * ty, f * tz


@kernel
def relative_rotations(q, la, lb, R, out):
    """World-frame rotation vector of each link's child a relative to its parent b:
    R_b log(q_b^-1 q_a), the angle in [0, pi], into out (3, links)."""
    for li in range(la.shape[0]):
        a, b = la[li], lb[li]
        tx, ty, tz = turn_between(
            q[b, 0], -q[b, 1], -q[b, 2], -q[b, 3], q[a, 0], q[a, 1], q[a, 2], q[a, 3]
        )  # q_b^-1 q_a
        out[0, li], out[1, li], out[2, li] = turn(R, b, tx, ty, tz)
