"""Contacts of the msd engine: found at the start of a step, remembered across steps.

A contact is a point pair between side A (a node, or a point of a body) and side B (a point
of a body, or the world): normal n from B to A, gap g0 (< 0: penetrating), the arms from the
bodies' centres, a penalty stiffness and a friction coefficient. Node spheres meet bodies and
the ground; boxes meet the ground and other bodies through their corners, spheres through
their surface point. In surface contact (the msd option ``surface_contact``) box corners and
edge midpoints, and spheres, also meet the mesh's surface triangles, as a shell of the node
radius; the force is spread to the triangle's three nodes by the contact point's barycentric
coordinates, so that a load cannot slip between stretched nodes. The friction's memory (the
slip of the tangential spring, the normal force) is carried from step to step by a key that
names the pair and the feature.
"""

from __future__ import annotations

import math

from springmesh.engines.msd.solver import (
    TRIANGLE,
    contact_motion,
    kernel,
    njit,
    rotate_by,
    triangle_motion,
    triangle_start,
    turn,
    turn_back,
)

BOX, SPHERE = 0, 1
KEY_STRIDE = 1 << 24  # contact key = side A code * stride + side B code (B: body + 1, world 0)
SURFACE_POINTS = 21  # per surface triangle and body: a box's 8 corners and 12 edge midpoints,
# or a sphere's nearest point (the last)


@kernel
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


@kernel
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


@kernel
def _corner(R, X, half, b, c):
    sx = half[b, 0] * (1.0 if c & 1 else -1.0)
    sy = half[b, 1] * (1.0 if c & 2 else -1.0)
    sz = half[b, 2] * (1.0 if c & 4 else -1.0)
    return turn(R, b, sx, sy, sz)


@njit(inline="always")
def _mobile_mass(mass, free, b):
    """A body's mass, 0 where it cannot be moved (kinematic)."""
    return mass[b] if free[b] else 0.0


@kernel
def find_contacts(
    h, x, v, collider, node_free, node_r, node_mass, node_mu,
    shape, R, X, V, half, radius, bound, mass, free, mu,
    ground, ground_z, ground_mu, stiffness,
    out_i, out_f, cap, reach,
):  # fmt: skip
    """Contacts at the start of a step, into out_i (C, 3: node, body A, body B; plus the key
    in column 3) and out_f (C, 14: arm A, arm B, normal, gap, kappa, mu). Returns how many
    there are (they are written only up to ``cap``: call again with room if more). ``reach``:
    scratch, one per body."""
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
    for b in range(n_bodies):
        sp = math.sqrt(V[b, 0] ** 2 + V[b, 1] ** 2 + V[b, 2] ** 2)
        wr = math.sqrt(V[b, 3] ** 2 + V[b, 4] ** 2 + V[b, 5] ** 2) * bound[b]
        reach[b] = 2.0 * h * (sp + wr)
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
                    c[4], c[5], c[6], c[0], c[1], c[2], gap, mi, _mobile_mass(mass, free, b),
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
            ma, mb = _mobile_mass(mass, free, a), _mobile_mass(mass, free, b)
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


@kernel
def _box_point(R, X, half, b, k):
    """Point k of box b relative to its centre (world frame): corners 0-7, then the 12 edge
    midpoints (the edge along axis (k - 8) // 4, at the signs of its other two axes)."""
    if k < 8:
        return _corner(R, X, half, b, k)
    axis, signs = (k - 8) // 4, (k - 8) % 4
    s1 = 1.0 if signs & 1 else -1.0
    s2 = 1.0 if signs & 2 else -1.0
    if axis == 0:
        return turn(R, b, 0.0, s1 * half[b, 1], s2 * half[b, 2])
    if axis == 1:
        return turn(R, b, s1 * half[b, 0], 0.0, s2 * half[b, 2])
    return turn(R, b, s1 * half[b, 0], s2 * half[b, 1], 0.0)


@njit(inline="always")
def _dist2(x, i, cx, cy, cz):
    return (x[i, 0] - cx) ** 2 + (x[i, 1] - cy) ** 2 + (x[i, 2] - cz) ** 2


@njit(inline="always")
def _speed2(v, i):
    return v[i, 0] ** 2 + v[i, 1] ** 2 + v[i, 2] ** 2


@kernel
def find_surface_contacts(
    h, x, v, tris, node_free, node_r, node_mass, node_mu,
    shape, R, X, V, half, radius, bound, mass, free, mu, stiffness,
    out_i, out_f, out_t, out_w, count, cap, arms,
):  # fmt: skip
    """Box points and spheres against the surface triangles ``tris`` (T, 3), appended after
    ``count`` contacts (side A: the triangle's point under the body's point, at barycentric
    weights into out_w, nodes into out_t; side B: the body). The triangle is a shell of the
    node radius: a point meets it where its projection falls inside the triangle. Returns
    the new count (written only up to ``cap``). ``arms``: scratch (SURFACE_POINTS - 1, 3)."""
    n_nodes, n_bodies = x.shape[0], X.shape[0]
    inv_h2 = stiffness / (h * h)
    code0 = n_nodes + 9 * n_bodies
    for b in range(n_bodies):
        sp = math.sqrt(V[b, 0] ** 2 + V[b, 1] ** 2 + V[b, 2] ** 2)
        wr = math.sqrt(V[b, 3] ** 2 + V[b, 4] ** 2 + V[b, 5] ** 2) * bound[b]
        reach = 2.0 * h * (sp + wr)
        mb = mass[b] if free[b] else 0.0
        m = 0.5 * (node_mu + mu[b])
        n_points = 20 if shape[b] == BOX else 1
        for k in range(n_points if shape[b] == BOX else 0):
            arms[k, 0], arms[k, 1], arms[k, 2] = _box_point(R, X, half, b, k)
        for t in range(tris.shape[0]):
            i0, i1, i2 = tris[t, 0], tris[t, 1], tris[t, 2]
            cx = (x[i0, 0] + x[i1, 0] + x[i2, 0]) / 3.0
            cy = (x[i0, 1] + x[i1, 1] + x[i2, 1]) / 3.0
            cz = (x[i0, 2] + x[i1, 2] + x[i2, 2]) / 3.0
            rho = max(
                _dist2(x, i0, cx, cy, cz), _dist2(x, i1, cx, cy, cz), _dist2(x, i2, cx, cy, cz)
            )
            # the pair's reach: the body's and the triangle's motion over a step, and more
            vt = max(_speed2(v, i0), _speed2(v, i1), _speed2(v, i2))
            margin = 0.5 * node_r + 2.0 * h * math.sqrt(vt) + reach
            lim = bound[b] + math.sqrt(rho) + node_r + margin
            if (X[b, 0] - cx) ** 2 + (X[b, 1] - cy) ** 2 + (X[b, 2] - cz) ** 2 > lim * lim:
                continue
            e1x, e1y, e1z = x[i1, 0] - x[i0, 0], x[i1, 1] - x[i0, 1], x[i1, 2] - x[i0, 2]
            e2x, e2y, e2z = x[i2, 0] - x[i0, 0], x[i2, 1] - x[i0, 1], x[i2, 2] - x[i0, 2]
            nx, ny, nz = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
            area2 = math.sqrt(nx * nx + ny * ny + nz * nz)
            if area2 < 1e-12 * (rho + 1e-300):
                continue  # a degenerate (collapsed) triangle: its nodes still collide
            nx, ny, nz = nx / area2, ny / area2, nz / area2
            # the normal toward the body's centre: the side the body is on
            if (
                nx * (X[b, 0] - x[i0, 0]) + ny * (X[b, 1] - x[i0, 1]) + nz * (X[b, 2] - x[i0, 2])
                < 0
            ):
                nx, ny, nz = -nx, -ny, -nz
            for k in range(n_points):
                if shape[b] == BOX:
                    ax, ay, az = arms[k, 0], arms[k, 1], arms[k, 2]
                else:  # the sphere's point nearest the triangle's plane
                    ax, ay, az = -radius[b] * nx, -radius[b] * ny, -radius[b] * nz
                px, py, pz = X[b, 0] + ax, X[b, 1] + ay, X[b, 2] + az
                dist = nx * (px - x[i0, 0]) + ny * (py - x[i0, 1]) + nz * (pz - x[i0, 2])
                gap = dist - node_r
                # beyond the shell's far side by a body's size: the body is not over it
                if gap >= margin or gap < -(node_r + bound[b]):
                    continue
                # barycentric coordinates of the projection q = p - dist n
                qx, qy, qz = (
                    px - dist * nx - x[i0, 0],
                    py - dist * ny - x[i0, 1],
                    pz - dist * nz - x[i0, 2],
                )
                d11 = e1x * e1x + e1y * e1y + e1z * e1z
                d12 = e1x * e2x + e1y * e2y + e1z * e2z
                d22 = e2x * e2x + e2y * e2y + e2z * e2z
                q1 = qx * e1x + qy * e1y + qz * e1z
                q2 = qx * e2x + qy * e2y + qz * e2z
                den = d11 * d22 - d12 * d12
                w1 = (d22 * q1 - d12 * q2) / den
                w2 = (d11 * q2 - d12 * q1) / den
                w0 = 1.0 - w1 - w2
                if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                    continue
                # the triangle point's effective mass: its free nodes, by the weights squared
                inv = 0.0
                for i, w in ((i0, w0), (i1, w1), (i2, w2)):
                    if node_free[i]:
                        inv += w * w / node_mass[i]
                ma = 1.0 / inv if inv > 0.0 else 0.0
                if ma == 0.0 and mb == 0.0:
                    continue
                if count < cap:
                    out_i[count, 0], out_i[count, 1], out_i[count, 2] = TRIANGLE, -1, b
                    code = code0 + SURFACE_POINTS * t + (k if shape[b] == BOX else 20)
                    out_i[count, 3] = code * KEY_STRIDE + (b + 1)
                    out_f[count, 0], out_f[count, 1], out_f[count, 2] = 0.0, 0.0, 0.0
                    out_f[count, 3], out_f[count, 4], out_f[count, 5] = ax, ay, az
                    # normal from B (the body) to A (the triangle)
                    out_f[count, 6], out_f[count, 7], out_f[count, 8] = -nx, -ny, -nz
                    out_f[count, 9] = gap
                    red = ma if mb <= 0.0 else (mb if ma <= 0.0 else ma * mb / (ma + mb))
                    out_f[count, 10] = inv_h2 * red
                    out_f[count, 11] = m
                    out_t[count, 0], out_t[count, 1], out_t[count, 2] = i0, i1, i2
                    out_w[count, 0], out_w[count, 1], out_w[count, 2] = w0, w1, w2
                count += 1
    return count


@kernel
def carry_contacts(keys, normal, prev_keys, prev_order, prev_slip, prev_lambda, prev_body, turn,
                   slip, lam):  # fmt: skip
    """Slip and normal force of the contacts that existed in the last step (matched by key;
    ``prev_order``: the last step's contacts in the order of their keys, key_order); new
    contacts start at 0. A friction anchor is a point of the body on the contact's side B
    (``prev_body``; -1: the world): its slip turns with that body's last rotation (``turn``,
    rotation vectors), then into the new tangent plane."""
    count = prev_order.shape[0]
    for c in range(keys.shape[0]):
        lo, hi = 0, count  # the first of the last step's keys >= this one
        while lo < hi:
            mid = (lo + hi) // 2
            if prev_keys[prev_order[mid]] < keys[c]:
                lo = mid + 1
            else:
                hi = mid
        j = prev_order[lo] if lo < count else 0
        if lo < count and prev_keys[j] == keys[c]:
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


@kernel
def key_order(keys, order, buf):
    """order = the stable ascending order of keys (a bottom-up merge sort into scratch
    ``buf`` of the same length; numba's argsort allocates). Contacts are found nearly in
    key order: a pair of stretches already in order is copied, not merged."""
    n = keys.shape[0]
    for i in range(n):
        order[i] = i
    src, dst = order, buf
    in_buf = False
    width = 1
    while width < n:
        for lo in range(0, n, 2 * width):
            mid, hi = min(lo + width, n), min(lo + 2 * width, n)
            if mid >= hi or keys[src[mid - 1]] <= keys[src[mid]]:
                for t in range(lo, hi):
                    dst[t] = src[t]
                continue
            i, j, k = lo, mid, lo
            while i < mid and j < hi:
                if keys[src[j]] < keys[src[i]]:
                    dst[k] = src[j]
                    j += 1
                else:
                    dst[k] = src[i]
                    i += 1
                k += 1
            while i < mid:
                dst[k] = src[i]
                i += 1
                k += 1
            while j < hi:
                dst[k] = src[j]
                j += 1
                k += 1
        src, dst = dst, src
        in_buf = not in_buf
        width *= 2
    if in_buf:
        for i in range(n):
            order[i] = buf[i]


@kernel
def finish_contacts(u, n, h, body_off, rot_off, contacts):
    """After the step: each contact's slip (capped where it slid: the anchor follows), its
    normal force, and the deepest penetration."""
    c_node, c_body_a, c_arm_a, c_body_b, c_arm_b, c_normal, c_gap, c_kappa, c_mu = contacts[:9]
    slip, lam, tri, bary = contacts[9:]
    split = triangle_start(c_node)
    deepest = 0.0
    for ci in range(c_node.shape[0]):
        if ci < split:
            motion = contact_motion(
                u, n, h, body_off, rot_off, ci, c_node, c_body_a, c_arm_a, c_body_b, c_arm_b,
                c_normal, c_gap,
            )  # fmt: skip
        else:
            motion = triangle_motion(
                u, n, h, body_off, ci, tri, bary, c_body_b, c_arm_b, c_normal, c_gap
            )
        dx, dy, dz, dn, gap = motion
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
