"""Contacts of the msd engine: found at the start of a step, remembered across steps.

A contact is a point pair between side A (a node, or a point of a body) and side B (a point
of a body, or the world): normal n from B to A, gap g0 (< 0: penetrating), the arms from the
bodies' centres, a penalty stiffness and a friction coefficient. Node spheres meet bodies and
the ground; boxes meet the ground and other bodies through their corners, spheres through
their surface point. The friction's memory (the slip of the tangential spring, the normal
force) is carried from step to step by a key that names the pair and the feature.
"""

from __future__ import annotations

import math

import numpy as np

from springmesh.engines.msd.solver import contact_motion, njit, rotate_by, turn, turn_back

BOX, SPHERE = 0, 1
KEY_STRIDE = 1 << 24  # contact key = side A code * stride + side B code (B: body + 1, world 0)


@njit(cache=True)
def _point_vs_box(px, py, pz, R, X, half, b):
    """Closest approach of point p to box b: (normal out of the box, distance (< 0 inside),
    the box's surface point relative to its centre, world frame)."""
    dx, dy, dz = px - X[b, 0], py - X[b, 1], pz - X[b, 2]
    lx, ly, lz = turn_back(R, b, dx, dy, dz)  # local coordinates
    hx, hy, hz = half[b, 0], half[b, 1], half[b, 2]
    cx, cy, cz = min(max(lx, -hx), hx), min(max(ly, -hy), hy), min(max(lz, -hz), hz)
    ox, oy, oz = lx - cx, ly - cy, lz - cz
    dist = math.sqrt(ox * ox + oy * oy + oz * oz)
    if dist > 1e-12:
        nlx, nly, nlz = ox / dist, oy / dist, oz / dist
    else:  # inside: out through the nearest face
        ex, ey, ez = hx - abs(lx), hy - abs(ly), hz - abs(lz)
        nlx = nly = nlz = 0.0
        if ex <= ey and ex <= ez:
            nlx = 1.0 if lx >= 0 else -1.0
            cx, dist = nlx * hx, -ex
        elif ey <= ez:
            nly = 1.0 if ly >= 0 else -1.0
            cy, dist = nly * hy, -ey
        else:
            nlz = 1.0 if lz >= 0 else -1.0
            cz, dist = nlz * hz, -ez
    nx, ny, nz = turn(R, b, nlx, nly, nlz)
    ax, ay, az = turn(R, b, cx, cy, cz)
    return nx, ny, nz, dist, ax, ay, az


@njit(cache=True)
def _point_vs_body(px, py, pz, shape, R, X, half, radius, b):
    """(normal, distance from the surface, surface point relative to the centre) of body b."""
    if shape[b] == BOX:
        return _point_vs_box(px, py, pz, R, X, half, b)
    dx, dy, dz = px - X[b, 0], py - X[b, 1], pz - X[b, 2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if d > 1e-12:
        nx, ny, nz = dx / d, dy / d, dz / d
    else:
        nx, ny, nz = 0.0, 0.0, 1.0
    rr = radius[b]
    return nx, ny, nz, d - rr, rr * nx, rr * ny, rr * nz


@njit(cache=True)
def _corner(R, X, half, b, c):
    sx = half[b, 0] * (1.0 if c & 1 else -1.0)
    sy = half[b, 1] * (1.0 if c & 2 else -1.0)
    sz = half[b, 2] * (1.0 if c & 4 else -1.0)
    return turn(R, b, sx, sy, sz)


@njit(cache=True)
def find_contacts(
    h, x, v, collider, node_free, node_r, node_mass, node_mu,
    shape, R, X, V, half, radius, bound, mass, free, mu,
    ground, ground_z, ground_mu, stiffness,
    out_i, out_f, cap,
):  # fmt: skip
    """Contacts at the start of a step, into out_i (C, 3: node, body A, body B; plus the key
    in column 3) and out_f (C, 14: arm A, arm B, normal, gap, kappa, mu). Returns how many
    there are (they are written only up to ``cap``: call again with room if more)."""
    n_nodes, n_bodies = x.shape[0], X.shape[0]
    count = 0
    inv_h2 = stiffness / (h * h)

    def emit(count, node, ba, bb, code_a, ax, ay, az, bx, by, bz, nx, ny, nz, gap, ma, mb, m):
        if count < cap:
            out_i[count, 0], out_i[count, 1], out_i[count, 2] = node, ba, bb
            out_i[count, 3] = code_a * KEY_STRIDE + (bb + 1)
            out_f[count, 0], out_f[count, 1], out_f[count, 2] = ax, ay, az
            out_f[count, 3], out_f[count, 4], out_f[count, 5] = bx, by, bz
            out_f[count, 6], out_f[count, 7], out_f[count, 8] = nx, ny, nz
            out_f[count, 9] = gap
            # the contact stiffness: `stiffness` times the pair's reduced mass over h^2
            red = ma if mb <= 0.0 else (mb if ma <= 0.0 else ma * mb / (ma + mb))
            out_f[count, 10] = inv_h2 * red
            out_f[count, 11] = m
        return count + 1

    # The bodies' speeds set how far ahead a contact is looked for.
    reach = np.empty(n_bodies)
    for b in range(n_bodies):
        sp = math.sqrt(V[b, 0] ** 2 + V[b, 1] ** 2 + V[b, 2] ** 2)
        wr = math.sqrt(V[b, 3] ** 2 + V[b, 4] ** 2 + V[b, 5] ** 2) * bound[b]
        reach[b] = 2.0 * h * (sp + wr)
    mass_b = np.where(free, mass, 0.0)  # 0: immovable (kinematic)
    # Nodes against bodies and the ground.
    for i in range(n_nodes):
        if not collider[i]:
            continue
        px, py, pz = x[i, 0], x[i, 1], x[i, 2]
        vi = 2.0 * h * math.sqrt(v[i, 0] ** 2 + v[i, 1] ** 2 + v[i, 2] ** 2)
        margin = 0.5 * node_r + vi
        mi = node_mass[i] if node_free[i] else 0.0
        for b in range(n_bodies):
            if mi == 0.0 and not free[b]:
                continue
            dx, dy, dz = px - X[b, 0], py - X[b, 1], pz - X[b, 2]
            lim = bound[b] + node_r + margin + reach[b]
            if dx * dx + dy * dy + dz * dz > lim * lim:
                continue
            c = _point_vs_body(px, py, pz, shape, R, X, half, radius, b)
            gap = c[3] - node_r
            if gap < margin + reach[b]:
                # the node's side of the contact: its sphere's surface point facing b
                count = emit(
                    count, i, -1, b, i, -node_r * c[0], -node_r * c[1], -node_r * c[2],
                    c[4], c[5], c[6], c[0], c[1], c[2], gap, mi, mass_b[b],
                    0.5 * (node_mu + mu[b]),
                )  # fmt: skip
        if ground and mi > 0.0:
            gap = pz - node_r - ground_z
            if gap < margin:
                count = emit(
                    count, i, -1, -1, i, 0.0, 0.0, -node_r, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, gap,
                    mi, 0.0, 0.5 * (node_mu + ground_mu),
                )  # fmt: skip
    # Bodies against the ground and each other: box corners and sphere surfaces as points.
    for a in range(n_bodies):
        code = n_nodes + 9 * a
        if ground and free[a]:
            if shape[a] == BOX:
                for k in range(8):
                    cx, cy, cz = _corner(R, X, half, a, k)
                    gap = X[a, 2] + cz - ground_z
                    if gap < 0.1 * half[a, 2] + reach[a]:
                        count = emit(
                            count, -1, a, -1, code + k, cx, cy, cz, 0.0, 0.0, 0.0,
                            0.0, 0.0, 1.0, gap, mass[a], 0.0, 0.5 * (mu[a] + ground_mu),
                        )  # fmt: skip
            else:
                gap = X[a, 2] - radius[a] - ground_z
                if gap < 0.1 * radius[a] + reach[a]:
                    count = emit(
                        count, -1, a, -1, code + 8, 0.0, 0.0, -radius[a], 0.0, 0.0, 0.0,
                        0.0, 0.0, 1.0, gap, mass[a], 0.0, 0.5 * (mu[a] + ground_mu),
                    )  # fmt: skip
        for b in range(n_bodies):
            if b == a or not (free[a] or free[b]):
                continue
            dx, dy, dz = X[a, 0] - X[b, 0], X[a, 1] - X[b, 1], X[a, 2] - X[b, 2]
            lim = bound[a] + bound[b] + reach[a] + reach[b]
            if dx * dx + dy * dy + dz * dz > lim * lim:
                continue
            ma, mb = mass_b[a], mass_b[b]
            m = 0.5 * (mu[a] + mu[b])
            if shape[a] == BOX:  # a's corners against b (both orders are visited)
                if shape[b] == SPHERE:
                    continue  # the sphere is side A of this pair
                for k in range(8):
                    cx, cy, cz = _corner(R, X, half, a, k)
                    c = _point_vs_box(X[a, 0] + cx, X[a, 1] + cy, X[a, 2] + cz, R, X, half, b)
                    margin = 0.1 * min(half[a, 2], half[b, 2]) + reach[a] + reach[b]
                    if c[3] < margin:
                        count = emit(
                            count, -1, a, b, code + k, cx, cy, cz, c[4], c[5], c[6],
                            c[0], c[1], c[2], c[3], ma, mb, m,
                        )  # fmt: skip
            elif shape[b] == BOX or a < b:  # a sphere against a box or another sphere
                c = _point_vs_body(X[a, 0], X[a, 1], X[a, 2], shape, R, X, half, radius, b)
                gap = c[3] - radius[a]
                if gap < 0.1 * radius[a] + reach[a] + reach[b]:
                    ra = radius[a]
                    count = emit(
                        count, -1, a, b, code + 8, -ra * c[0], -ra * c[1], -ra * c[2],
                        c[4], c[5], c[6], c[0], c[1], c[2], gap, ma, mb, m,
                    )  # fmt: skip
    return count


@njit(cache=True)
def carry_contacts(keys, normal, prev_keys, prev_slip, prev_lambda, prev_body, turn, slip, lam):
    """Slip and normal force of the contacts that existed in the last step (matched by key,
    prev_keys sorted); new contacts start at 0. A friction anchor is a point of the body on
    the contact's side B (``prev_body``; -1: the world): its slip turns with that body's last
    rotation (``turn``, rotation vectors), then into the new tangent plane."""
    for c in range(keys.shape[0]):
        j = np.searchsorted(prev_keys, keys[c])
        if j < prev_keys.shape[0] and prev_keys[j] == keys[c]:
            sx, sy, sz = prev_slip[j, 0], prev_slip[j, 1], prev_slip[j, 2]
            b = prev_body[j]
            if b >= 0:
                sx, sy, sz = rotate_by(turn[b, 0], turn[b, 1], turn[b, 2], sx, sy, sz)
            sn = sx * normal[c, 0] + sy * normal[c, 1] + sz * normal[c, 2]
            slip[c, 0] = sx - sn * normal[c, 0]
            slip[c, 1] = sy - sn * normal[c, 1]
            slip[c, 2] = sz - sn * normal[c, 2]
            lam[c] = prev_lambda[j]
        else:
            slip[c, 0] = slip[c, 1] = slip[c, 2] = 0.0
            lam[c] = 0.0


@njit(cache=True)
def finish_contacts(
    u, h, body_off, rot_off, c_node, c_body_a, c_arm_a, c_body_b, c_arm_b, c_normal, c_gap, c_kappa,
    c_mu, slip, lam,
):  # fmt: skip
    """After the step: each contact's slip (capped where it slid: the anchor follows), its
    normal force, and the deepest penetration."""
    deepest = 0.0
    for ci in range(c_node.shape[0]):
        dx, dy, dz, dn, gap = contact_motion(
            u, h, body_off, rot_off, ci, c_node, c_body_a, c_arm_a, c_body_b, c_arm_b,
            c_normal, c_gap,
        )  # fmt: skip
        nx, ny, nz = c_normal[ci, 0], c_normal[ci, 1], c_normal[ci, 2]
        cap = c_mu[ci] * lam[ci] / c_kappa[ci]
        tx, ty, tz = (
            slip[ci, 0] + dx - dn * nx,
            slip[ci, 1] + dy - dn * ny,
            slip[ci, 2] + dz - dn * nz,
        )
        t = math.sqrt(tx * tx + ty * ty + tz * tz)
        scale = 1.0 if t <= cap else (cap / t if t > 0.0 else 0.0)
        slip[ci, 0], slip[ci, 1], slip[ci, 2] = tx * scale, ty * scale, tz * scale
        lam[ci] = c_kappa[ci] * max(-gap, 0.0)
        deepest = max(deepest, -gap)
    return deepest
