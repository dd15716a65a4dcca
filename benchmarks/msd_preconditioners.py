"""CG iterations on one of msd's own Newton systems under other preconditioners than its
block-Jacobi: what a node-local preconditioner could give, offline (docs/msd.md, "Fewer
passes in the product; what a node-local preconditioner can give").

    .venv/bin/python benchmarks/msd_preconditioners.py --joint spring --cells 50 --warmup 110

The scene is the paper workload's (``springmesh bench --workload paper``). After ``--warmup``
steps the next step's problem is captured, the Hessian assembled column by column from the
engine's own product (``solver.hess_mul``; about 70 s for SJ at 50 x 50, compiling the
kernels included), and SciPy's CG run on the free unknowns with each preconditioner
factored exactly (SuperLU). The
measure is the solver's: the block-Jacobi correction max |P^-1 r| [m/s], to fractions of the
first guess's and to 0.6 of the tolerance (where the engine stops). Last, the fill and solve
time of the node-node system factored whole.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from springmesh import engines
from springmesh.engines.msd import solver as sv
from springmesh.material import Material
from springmesh.scene import Box, Scene
from springmesh.topology import grid

GOALS = (0.1, 1e-2, 1e-4)  # fractions of the first guess's residual
FLOOR = 0.6e-6  # [m/s]: 0.6 of the engine's default tolerance, where its CG stops


def captured(joint: str, cells: int, warmup: int):
    top = grid((cells, cells), size=(20, 20))
    extra = {"freeze_rotation": True} if joint == "spring" else {}
    mat = Material(joint=joint, spring_model="unity", **extra)
    sim = engines.build(Scene(top, mat, (Box(edge=4, mass=10),)), "msd")
    sim.step(warmup)
    u, u0, free, _, nodes, springs, joints, bodies, contacts, work, *_ = sim._step_problem()
    grad = np.zeros(len(u))
    sv.evaluate(u, u0, nodes, springs, joints, bodies, contacts, work, grad, True)
    e, out, rows, cols, vals = np.zeros(len(u)), np.zeros(len(u)), [], [], []
    for j in range(len(u)):
        e[j] = 1.0
        sv.hess_mul(e, out, nodes, springs, joints, bodies, contacts, work)
        e[j] = 0.0
        nz = np.flatnonzero(out)
        rows.append(nz)
        cols.append(np.full(len(nz), j))
        vals.append(out[nz].copy())
    H = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))))
    f = np.flatnonzero(free)
    return H[f][:, f].tocoo(), -grad[f], _node_of(f, top.n_nodes, nodes[1]), top.n_nodes


def _node_of(j: np.ndarray, n: int, n_rot: int) -> np.ndarray:
    """Each unknown's node (translations and rotations are component-major), a body's
    unknowns after the nodes (n + body)."""
    out = np.where(j < 3 * n, j % n, 0)
    rot = (j >= 3 * n) & (j < 3 * n + 3 * n_rot)
    out[rot] = (j[rot] - 3 * n) % max(n_rot, 1)
    body = j >= 3 * n + 3 * n_rot
    out[body] = n + (j[body] - 3 * n - 3 * n_rot) // 6
    return out


def pcg(H, b, apply, measure) -> list[int | None]:
    """Iterations to each goal (GOALS x the first residual, then FLOOR), None where not
    reached in 400."""
    res0 = measure(b)
    goals = [g * res0 for g in GOALS] + [FLOOR]
    hits: list[int | None] = [None] * len(goals)
    r = b.copy()
    z = apply(r)
    q, rz = z.copy(), r @ z
    for it in range(1, 401):
        hq = H @ q
        r -= (rz / (q @ hq)) * hq
        m = measure(r)
        hits = [h if h is not None or m > g else it for h, g in zip(hits, goals, strict=True)]
        if all(h is not None for h in hits):
            break
        z = apply(r)
        rz_new = r @ z
        q = z + (rz_new / rz) * q
        rz = rz_new
    return hits


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--joint", choices=("spring", "configurable"), default="spring")
    p.add_argument("--cells", type=int, default=50)
    p.add_argument("--warmup", type=int, default=110, help="steps before the captured one")
    a = p.parse_args()
    t0 = time.perf_counter()
    H, b, node, n = captured(a.joint, a.cells, a.warmup)
    print(f"{H.shape[0]} free unknowns, {H.nnz} nonzeros, {time.perf_counter() - t0:.1f} s")
    ra, ca = node[H.row], node[H.col]
    nodes_ab = (ra < n) & (ca < n)
    ncol = a.cells + 1  # the grid's nodes are numbered row by row
    row_a, row_b, col_a, col_b = ra // ncol, ca // ncol, ra % ncol, ca % ncol
    same = ra == ca
    touching = np.unique(ca[(ra >= n) & (ca < n)])  # the nodes the cube's contacts couple
    cube = (np.isin(ra, touching) | (ra >= n)) & (np.isin(ca, touching) | (ca >= n))
    every = same | (nodes_ab & (abs(row_a - row_b) <= 1) & (abs(col_a - col_b) <= 1))
    masks = {
        "block-Jacobi (msd's)": same,
        "x lines": same | (nodes_ab & (row_a == row_b) & (abs(col_a - col_b) == 1)),
        "y lines": same | (nodes_ab & (col_a == col_b) & (abs(row_a - row_b) == 1)),
    }
    for k in (2, 3, 4, 8):
        patch = nodes_ab & (row_a // k == row_b // k) & (col_a // k == col_b // k)
        masks[f"{k}x{k} node patches"] = same | patch
    masks["the cube and its contacts' nodes as one block"] = same | cube
    masks["every node-node term, the cube apart"] = every
    masks["every node-node term and the cube's block"] = every | cube

    def factored(mask):
        M = sp.csc_matrix((H.data[mask], (H.row[mask], H.col[mask])), shape=H.shape)
        return sla.splu(M, permc_spec="MMD_AT_PLUS_A")

    bj = factored(same).solve
    H_csr = H.tocsr()
    print(f"{len(touching)} nodes touched by the cube; the first guess's residual "
          f"{np.abs(bj(b)).max():.3g} m/s")  # fmt: skip
    head = " / ".join([*(f"{g:g}" for g in GOALS), f"{FLOOR:g} m/s"])
    print(f"{'preconditioner':48s} CG iterations to {head}")
    for name, mask in masks.items():
        hits = pcg(H_csr, b, factored(mask).solve, lambda r: np.abs(bj(r)).max())
        print(f"{name:48s} " + " / ".join("-" if h is None else str(h) for h in hits))
    lu = factored(every)
    t0 = time.perf_counter()
    for _ in range(20):
        lu.solve(b)
    solve = (time.perf_counter() - t0) / 20
    print(f"the node-node system factored: {lu.L.nnz + lu.U.nnz} nonzeros in L + U, "
          f"a solve {solve * 1e3:.2f} ms")  # fmt: skip


if __name__ == "__main__":
    main()
