"""Static-equilibrium oracle: the rest state as the minimum of total potential energy.

Engine-independent, for checking every engine. The unknowns are the free nodes' positions,
their rotations where the link model turns nodes (the Configurable Joint), and the pose of
one rigid cube: a free rigid body (position and orientation), or guided: held centred and
upright so that it moves vertically only (see ``solve``'s ``load``). The links' energy is
their link model's (``links.model``): the axial or Unity Spring Joint (rotations frozen), or
the Configurable Joint with its linear drive, per-axis soft limit and angular drive.

The cube rests on the node spheres through unilateral, frictionless contact: a penalty
1/2 kappa p^2 on each sphere's penetration p into the box, with kappa raised until D_mean
stops changing. A frictionless contact acts through the sphere's centre, so it turns no node;
it does turn and push the cube where the mesh is not symmetric (a Configurable Joint mesh is
not: each joint's parent turns and its child does not, and a free cube slides and tilts on
it until the mesh's push balances). Newton's method on sparse matrices (the link models' exact
second derivatives and the contacts', shifted where indefinite) with a backtracking line
search. Rotations are updated
on the left, R <- exp(delta) R, so that a rotation's gradient is its torque's negative and the
rest found is where every force and torque balances.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl
from scipy.spatial.transform import Rotation

from springmesh import links, measure
from springmesh.errors import ParameterError, SimulationError, check_choice
from springmesh.scene import Box, Scene

_UP = np.array([1.0, 0.0, 0.0, 0.0])  # the identity quaternion (w, x, y, z)
# SuperLU's column ordering for the Newton matrix: minimum degree on A^T A. Measured on the
# 50-cell CJ bed's matrix (14,407 unknowns, 0.70 M entries): 0.40 s a solve, against 1.0 s
# with the default (COLAMD) and 2.6 s with MMD on A^T + A.
PERMUTATION = "MMD_ATA"


@dataclasses.dataclass(frozen=True)
class OracleResult:
    positions: np.ndarray  # (N, 3) node positions at rest
    load_height: float | None  # cube centre z at rest
    d_mean: float
    k_eq: float
    penalty: float  # final contact stiffness kappa [N/m]
    iterations: int  # Newton iterations, all penalty levels together
    contact_force: float  # total upward force of the spheres on the cube [N]
    quaternions: np.ndarray | None = None  # (N, 4) node orientations (w, x, y, z), if they turn
    load_pose: np.ndarray | None = None  # (7,) the cube's position and quaternion at rest
    model: str = ""  # the link model solved


def _box_contact(p, centre, rot, half, r):
    """Penetration (N,) of each sphere into the box at ``centre`` turned by ``rot`` (3, 3), its
    gradients with respect to the sphere centre (N, 3), the box centre (N, 3) and the box's
    rotation (left, world) (N, 3), and its curvature in the sphere centre (N, 3, 3): 0 over a
    face, -(I - n n^T - t t^T) / d round an edge (t along it), -(I - n n^T) / d at a corner."""
    rel = (p - centre) @ rot  # in the box's frame
    near = np.clip(rel, -half, half)
    out = rel - near
    dist = np.linalg.norm(out, axis=1)
    inside = dist <= 1e-12
    # A centre inside the box (deep penetration) is pushed out through the bottom face.
    near = np.where(inside[:, None], np.column_stack([rel[:, :2], np.full(len(p), -half[2])]), near)
    normal = np.where(inside[:, None], [0.0, 0.0, -1.0], out / np.maximum(dist, 1e-12)[:, None])
    pen = np.where(inside, r + (rel[:, 2] + half[2]), r - dist)
    n = normal @ rot.T  # world: from the box's surface towards the sphere's centre
    arm = near @ rot.T  # the surface point, from the box's centre
    # the distance's curvature: the axes on which the centre is past the box (clipped)
    past = (np.abs(out) > 0) & ~inside[:, None]
    local = past[:, :, None] * np.eye(3) - normal[:, :, None] * normal[:, None, :]
    curv = -(rot @ local @ rot.T) * (past.sum(axis=1) > 1)[:, None, None]
    curv /= np.maximum(dist, 1e-12)[:, None, None]
    return pen, -n, n, np.cross(arm, n), curv


def _scatter(dofs, grad, hess, nv, rows, cols, vals):
    """Add per-item gradients (K, D) and Hessians (K, D, D) over unknowns ``dofs`` (K, D)
    (-1: held) into a gradient (returned) and COO triplets."""
    held = dofs < 0
    g = np.bincount(
        np.where(held, 0, dofs).ravel(), weights=np.where(held, 0.0, grad).ravel(), minlength=nv
    )
    if hess is not None:
        both = ~held[:, :, None] & ~held[:, None, :]
        rows.append(np.broadcast_to(dofs[:, :, None], both.shape)[both])
        cols.append(np.broadcast_to(dofs[:, None, :], both.shape)[both])
        vals.append(hess[both])
    return g


def _dofs(first: np.ndarray) -> np.ndarray:
    """(K, 3) the three unknowns from each first unknown (-1 stays -1)."""
    return np.where(first[:, None] >= 0, first[:, None] + np.arange(3), -1)


@dataclasses.dataclass(frozen=True)
class _State:
    p: np.ndarray  # (N, 3) node positions
    q: np.ndarray | None  # (N, 4) node orientations, where they turn
    c: np.ndarray  # (3,) the cube's centre
    cq: np.ndarray  # (4,) its orientation


def solve(
    scene: Scene,
    spring_model: str | None = None,
    penalty: float | None = None,
    rtol: float = 1e-9,
    max_iter: int = 500,
    load: str = "guided",
    start: tuple[np.ndarray, np.ndarray | None, np.ndarray | None] | None = None,
) -> OracleResult:
    """Static rest state of ``scene`` (its first object, if any, must be a Box).

    ``spring_model`` overrides the material's link model ("axial", "unity", "configurable" or
    any registered one). ``load``: "guided" (the default), the cube moves vertically only,
    centred and upright; "free", it is a free rigid body. On a mirror-symmetric mesh (Spring
    Joints) the two agree: the centred cube is the free cube's equilibrium too, kept by
    symmetry even where, frictionless, it is a saddle (a flat membrane) that an engine's
    friction holds it on. A turning Configurable Joint mesh pushes a centred cube sideways,
    so only "free" is its frictionless rest; a free cube may find none (a small cube on a
    coarse mesh slides off the spheres' tops), which is an error that says so.
    ``start``: (node positions, node quaternions or None, cube pose (7,) or None) to start
    Newton from (an engine's rest, say) instead of the scene as built.
    """
    top, mat = scene.topology, scene.material
    if len(scene.objects) > 1 or (scene.objects and not isinstance(scene.objects[0], Box)):
        raise ParameterError("objects", scene.objects, "the oracle takes at most one Box")
    model = links.model(top, mat, spring_model)
    check_choice("load", load, ("guided", "free"))
    fixed = scene.fixed
    free = np.flatnonzero(~fixed)
    n_free = len(free)
    X = top.positions
    g = scene.gravity
    node_weight = mat.node_mass * g if mat.node_gravity else 0.0
    cube = scene.objects[0] if scene.objects else None
    guided = load == "guided" or cube is None
    r = mat.radius(top)
    turns = model.rotates
    # The unknowns: free nodes' translations, their rotations, the cube's translation (or
    # height, guided) and rotation. slot_*: each node's first unknown (-1: held).
    slot_x = np.full(top.n_nodes, -1)
    slot_x[free] = 3 * np.arange(n_free)
    n_x = 3 * n_free
    slot_r = np.full(top.n_nodes, -1)
    n_r = n_x if turns else 0
    if turns:
        slot_r[free] = n_x + 3 * np.arange(n_free)
    n_c = 0 if cube is None else (1 if guided else 6)
    nv = n_x + n_r + n_c
    a, b = top.links[:, 0], top.links[:, 1]
    ends = [slot_x[a], slot_x[b]] + ([slot_r[a], slot_r[b]] if turns else [])
    link_dofs = np.concatenate([_dofs(s) for s in ends], axis=1)  # (M, 3E)
    cube_dofs = (
        np.array([-1, -1, n_x + n_r, -1, -1, -1]) if guided else n_x + n_r + np.arange(6)
    )  # (6,) x, y, z, then the turn

    def unpack_step(step: np.ndarray, t: float):
        """The step's node translations (n_free, 3), node turns, cube translation and turn."""
        dc = np.zeros(6)
        if cube is not None:
            dc[cube_dofs >= 0] = step[cube_dofs[cube_dofs >= 0]]
        return (
            t * step[:n_x].reshape(-1, 3), t * step[n_x : n_x + n_r].reshape(-1, 3),
            t * dc[:3], t * dc[3:],
        )  # fmt: skip

    def moved(s: _State, step: np.ndarray, t: float) -> _State:
        dx, dr, dc, dcr = unpack_step(step, t)
        p = s.p.copy()
        p[free] += dx
        q = s.q
        if turns:
            q = q.copy()
            q[free] = (
                Rotation.from_rotvec(dr) * Rotation.from_quat(q[free], scalar_first=True)
            ).as_quat(scalar_first=True)
        cq = (Rotation.from_rotvec(dcr) * Rotation.from_quat(s.cq, scalar_first=True)).as_quat(
            scalar_first=True
        )
        return _State(p, q, s.c + dc, cq)

    def largest(step: np.ndarray) -> tuple[float, float]:
        """The step's largest move [m] and turn [rad] (each capped per Newton step)."""
        dx, dr, dc, dcr = unpack_step(step, 1.0)
        move = max(np.abs(dx).max(initial=0.0), np.abs(dc).max(initial=0.0))
        return move, max(np.abs(dr).max(initial=0.0), np.abs(dcr).max(initial=0.0))

    if cube is not None:
        half = cube.half_size
        cube_weight = cube.mass * g

    def contact(s: _State):
        rot = Rotation.from_quat(s.cq, scalar_first=True).as_matrix()
        pen, gp, gc, gr, curv = _box_contact(s.p, s.c, rot, half, r)
        touching = pen > 0  # fixed nodes too: they push on the cube, but do not move
        jac = np.concatenate([gp, gc, gr], axis=1)[touching]
        return pen[touching], touching, jac, curv[touching]

    def energy_grad_hess(s: _State, kappa: float, want_hess: bool = True):
        terms = model.terms(s.p, s.q, want_hess)
        energy = float(terms.energy.sum()) + node_weight * float(s.p[free, 2].sum())
        rows, cols, vals = [], [], []
        grad = _scatter(link_dofs, terms.grad.reshape(len(a), -1), terms.hess, nv, rows, cols, vals)
        grad[2:n_x:3] += node_weight
        if cube is not None:
            pen, touching, jac, curv = contact(s)  # jac: d pen / d (node, cube, cube turn)
            energy += cube_weight * s.c[2] + 0.5 * kappa * float(pen @ pen)
            grad[cube_dofs[2]] += cube_weight
            nodes = np.flatnonzero(touching)
            dofs = np.concatenate([_dofs(slot_x[nodes]), np.tile(cube_dofs, (len(nodes), 1))], 1)
            hess = None
            if want_hess:
                # Gauss-Newton: kappa J^T J, PSD; exact, kappa pen d2 pen too: the curvature
                # round the box's edges and corners in the node's and the cube's translations
                # (in its turn, Gauss-Newton only)
                hess = kappa * jac[:, :, None] * jac[:, None, :]
                bend = kappa * pen[:, None, None] * curv * (want_hess == "exact")
                hess[:, :3, :3] += bend
                hess[:, 3:6, 3:6] += bend
                hess[:, :3, 3:6] -= bend
                hess[:, 3:6, :3] -= bend
            grad += _scatter(dofs, kappa * pen[:, None] * jac, hess, nv, rows, cols, vals)
        h = None
        if want_hess:
            h = sp.coo_matrix(
                (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                shape=(nv, nv),
            ).tocsc()
        return energy, grad, h

    q0 = np.tile(_UP, (top.n_nodes, 1)) if turns else None
    c0 = np.zeros(3)
    if cube is not None:
        c0 = scene.object_position(0).astype(float)
        c0[2] -= scene.drop_gap + 1e-9  # touching the top spheres
    state = _State(X.copy(), q0, c0, _UP.copy())
    if start is not None:
        p_s, q_s, pose = start
        q = q0 if q_s is None or not turns else np.asarray(q_s, dtype=float).copy()
        c, cq = (c0, _UP) if pose is None else (np.asarray(pose[:3]), np.asarray(pose[3:]))
        state = _State(np.asarray(p_s, dtype=float).copy(), q, c.astype(float), cq.astype(float))
    scale = model.stiffest() or 1.0
    kappa = penalty if penalty is not None else 1e3 * scale
    iterations = 0
    last_dm = None
    for _level in range(12):
        try:
            state, its = _newton(
                energy_grad_hess, moved, largest, state, kappa, rtol, max_iter, scale, 0.5 * r
            )
        except SimulationError as e:
            if guided:
                raise
            raise SimulationError(
                f"{e}: a free load may have no rest here (it slides off the spheres' tops or "
                "between them); load='guided' holds it centred and upright"
            ) from None
        iterations += its
        dm = measure.d_mean(X, state.p, fixed)
        if cube is None or penalty is not None:
            break
        if last_dm is not None and abs(dm - last_dm) <= 1e-5 * max(abs(dm), 1e-9):
            break
        last_dm = dm
        kappa *= 10.0
    force = 0.0
    if cube is not None:
        pen, _, jac, _ = contact(state)
        force = -float(kappa * pen @ jac[:, 5])  # -dE/dz of the contacts: the push up
    mass = cube.mass if cube else 0.0
    return OracleResult(
        positions=state.p,
        load_height=float(state.c[2]) if cube else None,
        d_mean=dm,
        k_eq=measure.k_eq(mass, dm, g) if mass else math.inf,
        penalty=kappa,
        iterations=iterations,
        contact_force=force,
        quaternions=state.q,
        load_pose=np.concatenate([state.c, state.cq]) if cube else None,
        model=model.name,
    )


def _newton(fun, moved, largest, state, kappa, rtol, max_iter, scale, max_move):
    """Newton with backtracking (Armijo) line search; regularised when the Hessian is singular.

    No coordinate moves more than ``max_move`` (and nothing turns more than 0.5 rad) in one
    step, so that the cube cannot tunnel past the spheres (the energy is unbounded below once
    it loses contact).
    """
    # PSD Hessians (the link models', Gauss-Newton for the contacts) until a full step is
    # taken, then the exact ones, which converge quadratically near rest: on the 20-cell CJ
    # bed (10 kg, 4 m cube) 147 Newton steps with PSD ones throughout, 69 with exact ones
    # throughout, 26 so.
    exact = False
    e, g, h = fun(state, kappa)
    g0 = max(np.linalg.norm(g), 1e-30)
    n = len(g)
    eye = sp.identity(n, format="csc")
    for it in range(1, max_iter + 1):
        # An exact Hessian may be indefinite: shift it until the step descends (Levenberg),
        # from a regularisation that only keeps it invertible.
        for shift in 1e-8 * scale * 10.0 ** np.arange(0, 12, 2):
            try:
                step = spl.spsolve(h + shift * eye, -g, permc_spec=PERMUTATION)
            except RuntimeError:
                continue
            if np.all(np.isfinite(step)) and g @ step < 0:
                break
        else:
            step = -g / scale  # no shift gave a descent direction: gradient descent
        move, turn = largest(step)
        t = min(1.0, max_move / max(move, 1e-300), 0.5 / max(turn, 1e-300))
        while True:
            e_new, _, _ = fun(moved(state, step, t), kappa, want_hess=False)
            if e_new <= e + 1e-4 * t * (g @ step) or t < 1e-10:
                break
            t *= 0.5
        state = moved(state, step, t)
        exact = exact or t == 1.0
        e, g, h = fun(state, kappa, "exact" if exact else True)
        if np.linalg.norm(g) <= rtol * max(g0, scale * 1e-3) or np.linalg.norm(t * step) < 1e-13:
            return state, it
    raise SimulationError(f"oracle: Newton did not converge in {max_iter} iterations")
