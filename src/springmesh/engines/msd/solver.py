"""The msd engine's compiled solver: one backward-Euler step as energy minimisation.

Unknowns are the velocities u of the step, in one flat vector: 3 per node (translation),
then 3 per node for the nodes' rotation (only for Configurable Joints with free rotation),
then 6 per rigid body (linear, angular; world frame). The step minimises the incremental
potential

    Phi(u) = 1/2 (u - u0)^T M (u - u0) + 1/2 u^T D u - h f . u   inertia, drag, forces
           + sum_links U_l(x0 + h u) + h 1/2 (J_l u)^T C_l (J_l u)  links (springmesh.links)
           + sum_contacts U_c(gap, slip)                          contact and friction

whose gradient is the backward-Euler residual and whose Hessian is M + D + h C + h^2 K. It
is minimised by Newton iterations with a block-Jacobi preconditioned CG and an Armijo line
search, so Phi never rises: the step is stable for any stiffness, damping and dt. The links'
Hessian blocks are evaluated once per step, at the first guess (the chord method: the
springs barely turn within a step, and each iteration then costs one gradient pass); the
contacts' blocks follow every iterate. A step ends when every unknown's residual, as a
velocity (|grad_j| / m_j), is below the tolerance: at rest that is the static equilibrium.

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

import numpy as np
from numba import njit as _njit

from springmesh.links import axial_damper_1, drive_1, range_spring_1, soft_limit_1

WORLD = -1  # a contact side that is the world (the ground)
TRIANGLE = -2  # a contact's side A that is a point of a surface triangle (surface contact)
# Penetration below a nanometre is touching, not pushing: a pad placed exactly at a surface
# must not register a force from round-off in its coordinates.
SKIN = 1e-9  # [m]

# Fast math that still sees NaN and inf (the explosion guard relies on them), and numpy's
# error model (no ZeroDivisionError checks in the inner loops): 15-25 % faster, measured.
# Reassociation vectorises the reductions (a dot product: 5x faster) but slows the
# matrix-vector product's scatter loop (2x, measured): that one goes without it. The kernels
# release the GIL, so that independent simulations step on several threads (springmesh.batch).
FLAGS = dict(
    cache=True,
    nogil=True,
    error_model="numpy",
    fastmath={"contract", "arcp", "nsz", "afn", "reassoc"},
)
NO_REASSOC = {"fastmath": {"contract", "arcp", "nsz", "afn"}}


def njit(*args, **kwargs):
    """numba's njit with the engine's flags."""
    return _njit(*args, **{**FLAGS, **kwargs})


# -- 3x3 symmetric blocks, stored as (xx, xy, xz, yy, yz, zz) ---------------------------------
@njit(inline="always")
def _sym_mul(S, i, px, py, pz):
    return (
        S[i, 0] * px + S[i, 1] * py + S[i, 2] * pz,
        S[i, 1] * px + S[i, 3] * py + S[i, 4] * pz,
        S[i, 2] * px + S[i, 4] * py + S[i, 5] * pz,
    )


@njit
def _sym_inverse_into(S, out):
    """Inverse of each symmetric 3x3 block (rows of S) into ``out``."""
    for i in range(S.shape[0]):
        a, b, c, d, e, f = S[i, 0], S[i, 1], S[i, 2], S[i, 3], S[i, 4], S[i, 5]
        c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
        det = a * c00 + b * c01 + c * c02
        inv = 1.0 / det if det != 0.0 else 0.0
        out[i, 0], out[i, 1], out[i, 2] = c00 * inv, c01 * inv, c02 * inv
        out[i, 3] = (a * f - c * c) * inv
        out[i, 4] = (b * c - a * e) * inv
        out[i, 5] = (a * d - b * b) * inv


@njit(inline="always")
def _add_cross_sym(D, i, S, li, rx, ry, rz, scale):
    """D[i] += scale [r]x^T S [r]x (sym rows): the rotational block of an arm r."""
    s00, s01, s02, s11, s12, s22 = S[li, 0], S[li, 1], S[li, 2], S[li, 3], S[li, 4], S[li, 5]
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


# -- contact sides ---------------------------------------------------------------------------
@njit(inline="always")
def point_velocity(u, body_off, rot_off, node, body, arm, k):
    """Velocity of a contact side's point: a node's (v, plus w x r where nodes rotate,
    ``rot_off`` >= 0: the contact is on the sphere's surface), a body point's (v + w x r), or
    the world's (0)."""
    if node >= 0:
        vx, vy, vz = u[3 * node], u[3 * node + 1], u[3 * node + 2]
        if rot_off < 0:
            return vx, vy, vz
        o = rot_off + 3 * node
        wx, wy, wz = u[o], u[o + 1], u[o + 2]
    elif body < 0:
        return 0.0, 0.0, 0.0
    else:
        o = body_off + 6 * body
        vx, vy, vz = u[o], u[o + 1], u[o + 2]
        wx, wy, wz = u[o + 3], u[o + 4], u[o + 5]
    rx, ry, rz = arm[k, 0], arm[k, 1], arm[k, 2]
    return vx + wy * rz - wz * ry, vy + wz * rx - wx * rz, vz + wx * ry - wy * rx


@njit(inline="always")
def side_a_velocity(u, body_off, rot_off, contacts, ci):
    """Velocity of contact ci's side-A point: a node's, a body point's, or a point of a
    surface triangle (its nodes' velocities weighted by the point's barycentric coordinates;
    the triangle is the nodes' shell and does not turn with them)."""
    node = contacts[0][ci]
    if node != TRIANGLE:
        return point_velocity(u, body_off, rot_off, node, contacts[1][ci], contacts[2], ci)
    tri, bary = contacts[11], contacts[12]
    vx = vy = vz = 0.0
    for k in range(3):
        j, w = 3 * tri[ci, k], bary[ci, k]
        vx += w * u[j]
        vy += w * u[j + 1]
        vz += w * u[j + 2]
    return vx, vy, vz


@njit(inline="always")
def contact_motion(u, h, body_off, rot_off, contacts, ci):
    """Contact ci over the step: relative displacement h u_rel (3), its normal part, and the
    gap at the end of the step (linear in u; a penetration under SKIN does not count)."""
    c_normal, c_gap = contacts[5], contacts[6]
    ua = side_a_velocity(u, body_off, rot_off, contacts, ci)
    ub = point_velocity(u, body_off, rot_off, WORLD, contacts[3][ci], contacts[4], ci)
    dx, dy, dz = h * (ua[0] - ub[0]), h * (ua[1] - ub[1]), h * (ua[2] - ub[2])
    dn = c_normal[ci, 0] * dx + c_normal[ci, 1] * dy + c_normal[ci, 2] * dz
    return dx, dy, dz, dn, c_gap[ci] + dn + SKIN


@njit(inline="always")
def add_to_sides(g, body_off, rot_off, contacts, ci, fx, fy, fz, scale):
    """g += scale J^T f for contact ci: f on side A, -f on side B."""
    node = contacts[0][ci]
    if node == TRIANGLE:
        tri, bary = contacts[11], contacts[12]
        for k in range(3):
            j, w = 3 * tri[ci, k], scale * bary[ci, k]
            g[j] += w * fx
            g[j + 1] += w * fy
            g[j + 2] += w * fz
    else:
        _add_to_side(
            g, body_off, rot_off, node, contacts[1][ci], contacts[2], ci, fx, fy, fz, scale
        )
    _add_to_side(g, body_off, rot_off, WORLD, contacts[3][ci], contacts[4], ci, fx, fy, fz, -scale)


@njit(inline="always")
def _add_to_side(g, body_off, rot_off, node, body, arm, k, fx, fy, fz, sign):
    """g += sign J^T f for a contact side (a node: f, and r x f where nodes rotate; a body:
    f and r x f)."""
    if node >= 0:
        g[3 * node] += sign * fx
        g[3 * node + 1] += sign * fy
        g[3 * node + 2] += sign * fz
        if rot_off < 0:
            return
        o = rot_off + 3 * node
    elif body >= 0:
        o = body_off + 6 * body
        g[o] += sign * fx
        g[o + 1] += sign * fy
        g[o + 2] += sign * fz
        o += 3
    else:
        return
    rx, ry, rz = arm[k, 0], arm[k, 1], arm[k, 2]
    g[o] += sign * (ry * fz - rz * fy)
    g[o + 1] += sign * (rz * fx - rx * fz)
    g[o + 2] += sign * (rx * fy - ry * fx)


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


# -- the incremental potential ------------------------------------------------------------
@njit
def evaluate(u, u0, nodes, springs, joints, bodies, contacts, work, grad, first):
    """Phi(u), its gradient into ``grad``; the contacts' blocks and forces into ``work``.

    ``first``: also the step's link blocks and the nodes' diagonal blocks (into ``work``),
    at this u. Tuples (see MsdSimulation._problem):
      nodes    = (h, n_rot, m, drag, inertia, angular_drag, x0, force, R)
      springs  = (a, b, offset, lo, hi, k, c)
      joints   = (a, b, d0, k, c, ks, cs, limit, kl, cl, theta0)
      bodies   = (mass (K, 6, 6), force (K, 6))
      contacts = (node, body_a, arm_a, body_b, arm_b, normal, gap, kappa, mu, slip0, lambda,
                  tri, bary): node TRIANGLE puts side A on triangle tri at weights bary
      work     = (damp_n, damp_c, spring_h, rho, joint_h, joint_ht, diag, diag_r,
                  contact_s, contact_f)
    """
    h, n_rot, m, drag, inertia, angular_drag, x0, force, R = nodes
    damp_n, damp_c, spring_h, rho, joint_h, joint_ht, diag, diag_r, contact_s, contact_f = work
    n = x0.shape[0]
    rot_off = 3 * n
    body_off = 3 * n + 3 * n_rot
    rot_c = rot_off if n_rot > 0 else -1  # contacts turn the nodes where they rotate
    hh = h * h
    energy = 0.0
    # Inertia, drag and applied forces of the nodes.
    for i in range(n):
        for d in range(3):
            j = 3 * i + d
            dv = u[j] - u0[j]
            energy += 0.5 * m[i] * dv * dv + 0.5 * drag[i] * u[j] * u[j] - h * force[i, d] * u[j]
            grad[j] = m[i] * dv + drag[i] * u[j] - h * force[i, d]
    for i in range(n_rot):
        for d in range(3):
            j = rot_off + 3 * i + d
            dv = u[j] - u0[j]
            energy += 0.5 * inertia[i] * dv * dv + 0.5 * angular_drag[i] * u[j] * u[j]
            grad[j] = inertia[i] * dv + angular_drag[i] * u[j]
    if first:
        for i in range(n):
            md = m[i] + drag[i]
            diag[i, 0], diag[i, 1], diag[i, 2], diag[i, 3], diag[i, 4], diag[i, 5] = (
                md,
                0.0,
                0.0,
                md,
                0.0,
                md,
            )
        for i in range(n_rot):
            md = inertia[i] + angular_drag[i]
            diag_r[i, 0], diag_r[i, 1], diag_r[i, 2] = md, 0.0, 0.0
            diag_r[i, 3], diag_r[i, 4], diag_r[i, 5] = md, 0.0, md
    body_mass, body_force = bodies
    for b in range(body_mass.shape[0]):
        o = body_off + 6 * b
        for r in range(6):
            s = 0.0
            for c in range(6):
                s += body_mass[b, r, c] * (u[o + c] - u0[o + c])
            grad[o + r] = s - h * body_force[b, r]
            energy += 0.5 * s * (u[o + r] - u0[o + r]) - h * body_force[b, r] * u[o + r]

    # Spring Joints: links.range_spring_1 on w = x_b - x_a - offset at the end of the step;
    # the damper links.axial_damper_1 along w at the start of the step, while the spring acts.
    la, lb, off, lo, hi, k, c = springs
    for li in range(la.shape[0]):
        a, b = la[li], lb[li]
        w0x = x0[b, 0] - x0[a, 0] - off[li, 0]
        w0y = x0[b, 1] - x0[a, 1] - off[li, 1]
        w0z = x0[b, 2] - x0[a, 2] - off[li, 2]
        rx, ry, rz = u[3 * b] - u[3 * a], u[3 * b + 1] - u[3 * a + 1], u[3 * b + 2] - u[3 * a + 2]
        sp = range_spring_1(w0x + h * rx, w0y + h * ry, w0z + h * rz, lo[li], hi[li], k[li])
        if first:
            length = math.sqrt(w0x * w0x + w0y * w0y + w0z * w0z)
            inv = 1.0 / max(length, 1e-12)
            damp_n[li, 0], damp_n[li, 1], damp_n[li, 2] = w0x * inv, w0y * inv, w0z * inv
            acts = length >= hi[li] or (lo[li] > 0.0 and length <= lo[li])
            damp_c[li] = c[li] if acts else 0.0
            dm = axial_damper_1(w0x, w0y, w0z, 0.0, 0.0, 0.0, damp_c[li])
            for e in range(6):
                v = hh * sp[4 + e] + h * dm[3 + e]
                spring_h[li, e] = v
                diag[a, e] += v
                diag[b, e] += v
        nx, ny, nz = damp_n[li, 0], damp_n[li, 1], damp_n[li, 2]
        rate = nx * rx + ny * ry + nz * rz
        along = damp_c[li] * rate
        energy += sp[0] + 0.5 * h * along * rate
        gx, gy, gz = h * (sp[1] + along * nx), h * (sp[2] + along * ny), h * (sp[3] + along * nz)
        grad[3 * b] += gx
        grad[3 * b + 1] += gy
        grad[3 * b + 2] += gz
        grad[3 * a] -= gx
        grad[3 * a + 1] -= gy
        grad[3 * a + 2] -= gz

    # Configurable Joints (child a, parent b): the anchor error e = R_b^T (x_a - x_b) - d0 in
    # the parent's frame, linear drive + soft limit (links.angular_drive_1, soft_limit_1) and
    # their dampers; the angular drive on the relative rotation vector.
    ja, jb, d0, jk, jc, ks, cs, limit, kl, cl, theta0 = joints
    for li in range(ja.shape[0]):
        a, b = ja[li], jb[li]
        if first:  # the parent's anchor offset turned with it: rho = R_b d0 (world)
            if n_rot > 0:
                rho[li, 0], rho[li, 1], rho[li, 2] = turn(R, b, d0[li, 0], d0[li, 1], d0[li, 2])
            else:
                rho[li, 0], rho[li, 1], rho[li, 2] = d0[li, 0], d0[li, 1], d0[li, 2]
        px, py, pz = rho[li, 0], rho[li, 1], rho[li, 2]
        # rate of the world error: v_a - v_b + rho x w_b
        vx, vy, vz = u[3 * a] - u[3 * b], u[3 * a + 1] - u[3 * b + 1], u[3 * a + 2] - u[3 * b + 2]
        if n_rot > 0:
            o = rot_off + 3 * b
            wx, wy, wz = u[o], u[o + 1], u[o + 2]
            vx += py * wz - pz * wy
            vy += pz * wx - px * wz
            vz += px * wy - py * wx
        ex = x0[a, 0] - x0[b, 0] - px + h * vx
        ey = x0[a, 1] - x0[b, 1] - py + h * vy
        ez = x0[a, 2] - x0[b, 2] - pz + h * vz
        # into the parent's frame (R_b at the start of the step): e = R^T e_w
        if n_rot > 0:
            lx, ly, lz = turn_back(R, b, ex, ey, ez)
            qx, qy, qz = turn_back(R, b, vx, vy, vz)
        else:
            lx, ly, lz, qx, qy, qz = ex, ey, ez, vx, vy, vz
        dr = drive_1(lx, ly, lz, jk[li])  # the linear drive: 1/2 k |e|^2
        lm = soft_limit_1(lx, ly, lz, limit[li], kl[li])
        # dampers: c on every axis, the limit's c_l on the axes beyond the limit
        cx = jc[li] + (cl[li] if lm[4] > 0.0 else 0.0)
        cy = jc[li] + (cl[li] if lm[5] > 0.0 else 0.0)
        cz = jc[li] + (cl[li] if lm[6] > 0.0 else 0.0)
        fx, fy, fz = dr[1] + lm[1] + cx * qx, dr[2] + lm[2] + cy * qy, dr[3] + lm[3] + cz * qz
        energy += dr[0] + lm[0] + 0.5 * h * (cx * qx * qx + cy * qy * qy + cz * qz * qz)
        if n_rot > 0:  # back to the world frame: R f
            gx, gy, gz = turn(R, b, h * fx, h * fy, h * fz)
        else:
            gx, gy, gz = h * fx, h * fy, h * fz
        grad[3 * a] += gx
        grad[3 * a + 1] += gy
        grad[3 * a + 2] += gz
        grad[3 * b] -= gx
        grad[3 * b + 1] -= gy
        grad[3 * b + 2] -= gz
        if first:
            # h^2 (k + k_l active) + h (c + c_l active) per parent axis, turned to the world
            base = hh * jk[li] + h * jc[li]
            extra = hh * kl[li] + h * cl[li]
            s0 = base + (extra if lm[4] > 0.0 else 0.0)
            s1 = base + (extra if lm[5] > 0.0 else 0.0)
            s2 = base + (extra if lm[6] > 0.0 else 0.0)
            if n_rot > 0:
                e = 0
                for p in range(3):
                    for q in range(p, 3):
                        joint_h[li, e] = (
                            R[b, p, 0] * s0 * R[b, q, 0]
                            + R[b, p, 1] * s1 * R[b, q, 1]
                            + R[b, p, 2] * s2 * R[b, q, 2]
                        )
                        e += 1
            else:
                joint_h[li, 0], joint_h[li, 1], joint_h[li, 2] = s0, 0.0, 0.0
                joint_h[li, 3], joint_h[li, 4], joint_h[li, 5] = s1, 0.0, s2
            for e in range(6):
                diag[a, e] += joint_h[li, e]
                diag[b, e] += joint_h[li, e]
        if n_rot > 0:
            o = rot_off + 3 * b
            # the parent's rotation moves its anchor: J^T f = f x rho... d(rho x w)/dw = [rho]x
            grad[o] += gy * pz - gz * py
            grad[o + 1] += gz * px - gx * pz
            grad[o + 2] += gx * py - gy * px
            # angular drive on theta = theta0 + h (w_a - w_b) (world), damper c_s on w_a - w_b
            oa = rot_off + 3 * a
            tx, ty, tz = u[oa] - u[o], u[oa + 1] - u[o + 1], u[oa + 2] - u[o + 2]
            ad = drive_1(
                theta0[li, 0] + h * tx, theta0[li, 1] + h * ty, theta0[li, 2] + h * tz, ks[li]
            )
            energy += ad[0] + 0.5 * h * cs[li] * (tx * tx + ty * ty + tz * tz)
            g0 = h * (ad[1] + cs[li] * tx)
            g1 = h * (ad[2] + cs[li] * ty)
            g2 = h * (ad[3] + cs[li] * tz)
            grad[oa] += g0
            grad[oa + 1] += g1
            grad[oa + 2] += g2
            grad[o] -= g0
            grad[o + 1] -= g1
            grad[o + 2] -= g2
            if first:
                st = hh * ks[li] + h * cs[li]
                joint_ht[li] = st
                _add_cross_sym(diag_r, b, joint_h, li, px, py, pz, 1.0)
                for e in (0, 3, 5):
                    diag_r[a, e] += st
                    diag_r[b, e] += st

    # Contacts.
    c_normal, c_kappa, c_mu, c_slip0, c_lambda = (
        contacts[5],
        contacts[7],
        contacts[8],
        contacts[9],
        contacts[10],
    )
    for ci in range(c_normal.shape[0]):
        dx, dy, dz, dn, gap = contact_motion(u, h, body_off, rot_c, contacts, ci)
        nx, ny, nz = c_normal[ci, 0], c_normal[ci, 1], c_normal[ci, 2]
        kap = c_kappa[ci]
        fx = fy = fz = 0.0
        s0 = s1 = s2 = s3 = s4 = s5 = 0.0
        if gap < 0.0:
            energy += 0.5 * kap * gap * gap
            f = kap * gap
            fx, fy, fz = f * nx, f * ny, f * nz
            s0, s1, s2 = kap * nx * nx, kap * nx * ny, kap * nx * nz
            s3, s4, s5 = kap * ny * ny, kap * ny * nz, kap * nz * nz
        cap = c_mu[ci] * c_lambda[ci] / kap  # the slip at which friction reaches mu lambda
        if cap > 0.0:
            tx = c_slip0[ci, 0] + dx - dn * nx
            ty = c_slip0[ci, 1] + dy - dn * ny
            tz = c_slip0[ci, 2] + dz - dn * nz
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
        contact_s[ci, 0], contact_s[ci, 1], contact_s[ci, 2] = s0, s1, s2
        contact_s[ci, 3], contact_s[ci, 4], contact_s[ci, 5] = s3, s4, s5
        contact_f[ci, 0], contact_f[ci, 1], contact_f[ci, 2] = -fx, -fy, -fz
        add_to_sides(grad, body_off, rot_c, contacts, ci, fx, fy, fz, h)
    return energy


@njit(**NO_REASSOC)
def hess_mul(p, out, nodes, springs, joints, bodies, contacts, work, free):
    """out = H p, for the blocks that ``evaluate`` left in ``work``; fixed entries are 0."""
    h, n_rot, m, drag, inertia, angular_drag, x0, force, R = nodes
    damp_n, damp_c, spring_h, rho, joint_h, joint_ht, diag, diag_r, contact_s, contact_f = work
    n = x0.shape[0]
    rot_off = 3 * n
    body_off = 3 * n + 3 * n_rot
    rot_c = rot_off if n_rot > 0 else -1  # contacts turn the nodes where they rotate
    for i in range(n):
        md = m[i] + drag[i]
        out[3 * i], out[3 * i + 1], out[3 * i + 2] = (
            md * p[3 * i],
            md * p[3 * i + 1],
            md * p[3 * i + 2],
        )
    for i in range(n_rot):
        md = inertia[i] + angular_drag[i]
        for d in range(3):
            out[rot_off + 3 * i + d] = md * p[rot_off + 3 * i + d]
    body_mass = bodies[0]
    for b in range(body_mass.shape[0]):
        o = body_off + 6 * b
        for r in range(6):
            s = 0.0
            for c in range(6):
                s += body_mass[b, r, c] * p[o + c]
            out[o + r] = s
    la, lb = springs[0], springs[1]
    for li in range(la.shape[0]):
        a, b = la[li], lb[li]
        w = _sym_mul(
            spring_h,
            li,
            p[3 * b] - p[3 * a],
            p[3 * b + 1] - p[3 * a + 1],
            p[3 * b + 2] - p[3 * a + 2],
        )
        out[3 * b] += w[0]
        out[3 * b + 1] += w[1]
        out[3 * b + 2] += w[2]
        out[3 * a] -= w[0]
        out[3 * a + 1] -= w[1]
        out[3 * a + 2] -= w[2]
    ja, jb = joints[0], joints[1]
    for li in range(ja.shape[0]):
        a, b = ja[li], jb[li]
        vx, vy, vz = p[3 * a] - p[3 * b], p[3 * a + 1] - p[3 * b + 1], p[3 * a + 2] - p[3 * b + 2]
        if n_rot > 0:
            o = rot_off + 3 * b
            px, py, pz = rho[li, 0], rho[li, 1], rho[li, 2]
            vx += py * p[o + 2] - pz * p[o + 1]
            vy += pz * p[o] - px * p[o + 2]
            vz += px * p[o + 1] - py * p[o]
        t = _sym_mul(joint_h, li, vx, vy, vz)
        out[3 * a] += t[0]
        out[3 * a + 1] += t[1]
        out[3 * a + 2] += t[2]
        out[3 * b] -= t[0]
        out[3 * b + 1] -= t[1]
        out[3 * b + 2] -= t[2]
        if n_rot > 0:
            o = rot_off + 3 * b
            oa = rot_off + 3 * a
            out[o] += t[1] * pz - t[2] * py
            out[o + 1] += t[2] * px - t[0] * pz
            out[o + 2] += t[0] * py - t[1] * px
            st = joint_ht[li]
            for d in range(3):
                g = st * (p[oa + d] - p[o + d])
                out[oa + d] += g
                out[o + d] -= g
    hh = h * h
    c_body_b, c_arm_b = contacts[3], contacts[4]
    for ci in range(c_body_b.shape[0]):
        ua = side_a_velocity(p, body_off, rot_c, contacts, ci)
        ub = point_velocity(p, body_off, rot_c, WORLD, c_body_b[ci], c_arm_b, ci)
        t = _sym_mul(contact_s, ci, ua[0] - ub[0], ua[1] - ub[1], ua[2] - ub[2])
        add_to_sides(out, body_off, rot_c, contacts, ci, hh * t[0], hh * t[1], hh * t[2], 1.0)
    for j in range(out.shape[0]):
        if not free[j]:
            out[j] = 0.0


@njit
def preconditioner(h, n_rot, bodies, contacts, work, scratch, node_inv, rot_inv, body_inv):
    """Inverses of the Hessian's diagonal blocks: 3x3 per node (and per node rotation),
    6x6 per body."""
    diag, diag_r, contact_s = work[6], work[7], work[8]
    scratch[:] = diag
    body_off = 3 * diag.shape[0] + 3 * n_rot
    hh = h * h
    blocks = bodies[0].copy()
    c_node, c_body_a, c_arm_a, c_body_b, c_arm_b = contacts[:5]
    tri, bary = contacts[11], contacts[12]
    for ci in range(c_node.shape[0]):
        i = c_node[ci]
        if i >= 0:
            for e in range(6):
                scratch[i, e] += hh * contact_s[ci, e]
        elif i == TRIANGLE:  # the diagonal blocks w_k^2 S of the triangle's nodes
            for k in range(3):
                w2 = hh * bary[ci, k] * bary[ci, k]
                for e in range(6):
                    scratch[tri[ci, k], e] += w2 * contact_s[ci, e]
        elif c_body_a[ci] >= 0:
            _add_body_block(blocks, c_body_a[ci], c_arm_a, ci, contact_s, hh)
        if c_body_b[ci] >= 0:
            _add_body_block(blocks, c_body_b[ci], c_arm_b, ci, contact_s, hh)
    _sym_inverse_into(scratch, node_inv)
    if n_rot > 0:  # a touching node's rotation: [r]x^T S [r]x of its contact point's arm
        rot_blocks = diag_r.copy()
        for ci in range(c_node.shape[0]):
            i = c_node[ci]
            if i >= 0:
                a = c_arm_a
                _add_cross_sym(rot_blocks, i, contact_s, ci, a[ci, 0], a[ci, 1], a[ci, 2], hh)
        _sym_inverse_into(rot_blocks, rot_inv)
    for b in range(blocks.shape[0]):
        body_inv[b] = np.linalg.inv(blocks[b])
    return body_off


@njit
def precondition(r, z, n, n_rot, node_inv, rot_inv, body_inv, free):
    """z = P^-1 r (fixed entries 0); returns max |z| [m/s]."""
    for i in range(n):
        w = _sym_mul(node_inv, i, r[3 * i], r[3 * i + 1], r[3 * i + 2])
        z[3 * i], z[3 * i + 1], z[3 * i + 2] = w[0], w[1], w[2]
    o = 3 * n
    for i in range(n_rot):
        j = o + 3 * i
        w = _sym_mul(rot_inv, i, r[j], r[j + 1], r[j + 2])
        z[j], z[j + 1], z[j + 2] = w[0], w[1], w[2]
    o = 3 * n + 3 * n_rot
    for b in range(body_inv.shape[0]):
        for i in range(6):
            s = 0.0
            for j in range(6):
                s += body_inv[b, i, j] * r[o + 6 * b + j]
            z[o + 6 * b + i] = s
    out = 0.0
    for j in range(z.shape[0]):
        if free[j]:
            out = max(out, abs(z[j]))
        else:
            z[j] = 0.0
    return out


@njit
def change(u, u0, free):
    """max |u_j - u0_j| over the free unknowns: how much the step changes the velocities."""
    out = 0.0
    for j in range(u.shape[0]):
        if free[j]:
            out = max(out, abs(u[j] - u0[j]))
    return out


@njit
def dot(a, b):
    s = 0.0
    for j in range(a.shape[0]):
        s += a[j] * b[j]
    return s


@njit
def solve_step(
    u, u0, free, inv_mass, nodes, springs, joints, bodies, contacts, work, settings, stats
):
    """Minimise Phi from the guess ``u`` (fixed entries already set); ``u`` holds the answer.

    settings = (tol [m/s], max_newton, max_cg); stats[:] = Newton iterations, CG iterations,
    converged (1/0), final residual [m/s].
    """
    tol, rtol, max_newton, max_cg = settings
    h, n_rot = nodes[0], nodes[1]
    n_nodes = nodes[6].shape[0]
    n = u.shape[0]
    n_contacts = contacts[0].shape[0]
    n_bodies = bodies[0].shape[0]
    grad, grad_t = np.zeros(n), np.zeros(n)
    contact_s, contact_f = work[8], work[9]
    cs_t, cf_t = np.zeros((n_contacts, 6)), np.zeros((n_contacts, 3))
    work_t = work[:8] + (cs_t, cf_t)
    scratch = np.zeros((n_nodes, 6))
    node_inv, rot_inv = np.zeros((n_nodes, 6)), np.zeros((n_rot, 6))
    body_inv = np.zeros((n_bodies, 6, 6))
    d, r, z, q, hp, ut = (
        np.zeros(n),
        np.zeros(n),
        np.zeros(n),
        np.zeros(n),
        np.zeros(n),
        np.zeros(n),
    )

    energy = evaluate(u, u0, nodes, springs, joints, bodies, contacts, work, grad, True)
    newton = cg_total = 0
    res_before = np.inf
    while True:
        # The residual as a velocity error: the block-Jacobi correction z = P^-1 (-grad) [m/s]
        # (grad / m would overstate it by the contact stiffness at a touching node).
        preconditioner(h, n_rot, bodies, contacts, work, scratch, node_inv, rot_inv, body_inv)
        for j in range(n):
            d[j] = 0.0
            r[j] = -grad[j] if free[j] else 0.0
        res = precondition(r, z, n_nodes, n_rot, node_inv, rot_inv, body_inv, free)
        limit = max(tol, rtol * change(u, u0, free))
        if res <= limit or newton >= max_newton:
            break
        if res > 0.25 * res_before:
            # Slow: a link crossed a kink of its law (a range's end, a limit) since its block
            # was made. Newton's own blocks at this iterate restore the fast convergence.
            energy = evaluate(u, u0, nodes, springs, joints, bodies, contacts, work, grad, True)
            preconditioner(h, n_rot, bodies, contacts, work, scratch, node_inv, rot_inv, body_inv)
            for j in range(n):
                r[j] = -grad[j] if free[j] else 0.0
            res = precondition(r, z, n_nodes, n_rot, node_inv, rot_inv, body_inv, free)
        res_before = res
        newton += 1
        # PCG on H d = -grad, to a hundredth of the residual (or a tenth of the limit).
        q[:] = z
        rz = dot(r, z)
        target = max(1e-4 * res, 0.3 * limit)
        for _ in range(max_cg):
            cg_total += 1
            hess_mul(q, hp, nodes, springs, joints, bodies, contacts, work, free)
            qhq = dot(q, hp)
            if qhq <= 0.0:
                break
            alpha = rz / qhq
            for j in range(n):
                d[j] += alpha * q[j]
                r[j] -= alpha * hp[j]
            if precondition(r, z, n_nodes, n_rot, node_inv, rot_inv, body_inv, free) <= target:
                break
            rz_new = dot(r, z)
            beta = rz_new / rz
            rz = rz_new
            for j in range(n):
                q[j] = z[j] + beta * q[j]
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
        u[:] = ut
        energy = e_t
        grad, grad_t = grad_t, grad
        contact_s[:] = cs_t
        contact_f[:] = cf_t
    stats[0] = newton
    stats[1] = cg_total
    stats[2] = 1.0 if res <= limit else 0.0
    stats[3] = res


# -- orientations -----------------------------------------------------------------------------
@njit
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


@njit
def rotate_vectors(a, v, out):
    """out[i] = v[i] turned by the rotation vector a[i] (for tests and callers outside)."""
    for i in range(v.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = rotate_by(
            a[i, 0], a[i, 1], a[i, 2], v[i, 0], v[i, 1], v[i, 2]
        )


@njit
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


@njit
def relative_rotations(q, la, lb, R, out):
    """World-frame rotation vector of each link's child a relative to its parent b:
    R_b log(q_b^-1 q_a), the angle in [0, pi]."""
    for li in range(la.shape[0]):
        a, b = la[li], lb[li]
        aw, ax, ay, az = q[a, 0], q[a, 1], q[a, 2], q[a, 3]
        bw, bx, by, bz = q[b, 0], -q[b, 1], -q[b, 2], -q[b, 3]  # q_b^-1
        rw = bw * aw - bx * ax - by * ay - bz * az
        rx = bw * ax + bx * aw + by * az - bz * ay
        ry = bw * ay - bx * az + by * aw + bz * ax
        rz = bw * az + bx * ay - by * ax + bz * aw
        if rw < 0.0:
            rw, rx, ry, rz = -rw, -rx, -ry, -rz
        s = math.sqrt(rx * rx + ry * ry + rz * rz)
        f = 2.0 * math.atan2(s, rw) / s if s > 1e-12 else 2.0
        tx, ty, tz = f * rx, f * ry, f * rz
        out[li, 0], out[li, 1], out[li, 2] = turn(R, b, tx, ty, tz)
