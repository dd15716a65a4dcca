"""Measurements: pure functions of state arrays (no engine needed). Link forces come from
the force laws in ``links``.

Sign convention: displacements and D_mean are positive downward (a load pushes the mesh down).
"""

from __future__ import annotations

import numpy as np

from springmesh.links import link_vectors
from springmesh.links import static_force as link_forces  # noqa: F401  (a measurement too)
from springmesh.scene import GRAVITY


def node_deformation(reference: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(N,) vertical displacement of each node from its reference height, positive downward."""
    return np.asarray(reference)[:, 2] - np.asarray(positions)[:, 2]


def d_mean(reference: np.ndarray, positions: np.ndarray, fixed: np.ndarray) -> float:
    """Mean deflection D_mean over the non-fixed nodes [m], positive downward (paper eq. 1)."""
    free = ~np.asarray(fixed, dtype=bool)
    if not free.any():
        return 0.0
    return float(node_deformation(reference, positions)[free].mean())


def k_eq(mass: float, d_mean_value: float, g: float = GRAVITY) -> float:
    """Equivalent stiffness K_eq = m g / D_mean [N/m]; inf when nothing deflects."""
    return float(mass * g / d_mean_value) if d_mean_value > 0 else float("inf")


def link_elongation(
    links: np.ndarray, rest_length: np.ndarray, positions: np.ndarray
) -> np.ndarray:
    """(M,) length minus rest length [m] (axial strain times rest length)."""
    return np.linalg.norm(link_vectors(links, positions), axis=1) - rest_length


def max_speed(velocities: np.ndarray, skip: np.ndarray | None = None) -> float:
    """The largest |v| of (N, 3) velocities, the rows where ``skip`` is True left out (NaN
    if any is NaN). einsum: (v * v).sum(axis=1) took 52 us on 2,601 nodes, this 22 us."""
    v = np.asarray(velocities, float)
    if not len(v):
        return 0.0
    s2 = np.einsum("ij,ij->i", v, v)
    if skip is not None:
        s2 = s2[~skip]
    return float(np.sqrt(s2.max())) if len(s2) else 0.0


def centre_line_profile(
    reference: np.ndarray, positions: np.ndarray, layer_mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Deflection along the mesh's centre line y = y_mid: (x, downward displacement), sorted."""
    ref = np.asarray(reference)
    mask = np.ones(len(ref), bool) if layer_mask is None else np.asarray(layer_mask, bool)
    y = ref[:, 1]
    y_mid = ref[mask, 1][np.argmin(np.abs(ref[mask, 1] - (y[mask].max() + y[mask].min()) / 2))]
    on = mask & np.isclose(y, y_mid)
    order = np.argsort(ref[on, 0])
    return ref[on, 0][order], node_deformation(ref, positions)[on][order]


def intact_triangles(
    triangles: np.ndarray, links: np.ndarray, broken: np.ndarray | None
) -> np.ndarray:
    """(T,) bool: the surface triangles none of whose edges is a broken link, so that the
    surface opens where the mesh tears. ``broken``: (M,) bool over ``links``, or None."""
    tri = np.asarray(triangles, dtype=np.int64)
    if broken is None or not np.any(broken) or not len(tri):
        return np.ones(len(tri), bool)
    n = int(max(tri.max(), np.asarray(links).max())) + 1
    cut = np.sort(np.asarray(links, dtype=np.int64)[np.asarray(broken, bool)], axis=1)
    cut_keys = cut[:, 0] * n + cut[:, 1]
    edges = np.sort(np.stack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]], axis=1), axis=2)
    keys = edges[..., 0] * n + edges[..., 1]
    return ~np.isin(keys, cut_keys).any(axis=1)
