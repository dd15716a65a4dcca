"""The tasks' measures: pure functions of node positions (numpy only, no engine).

Coverage and the fold distance follow SoftGym's definitions (softgym/envs/cloth_flatten.py,
cloth_fold.py): coverage rasterises the nodes on a grid in the ground plane; the fold distance
is the mean distance of mirrored node pairs plus 1.2 times the fixed half's drift.
"""

from __future__ import annotations

import math

import numpy as np

COVERAGE_RESOLUTION = 100  # cells per side of the raster, as SoftGym's
FOLD_DRIFT_WEIGHT = 1.2  # SoftGym's weight of the fixed half's drift


def mirror_pairs(rest: np.ndarray, centre_x: float, tol: float = 1e-6) -> np.ndarray:
    """(P, 2) node pairs mirrored across the line x = centre_x in the rest positions: first
    the node of the half that moves (x > centre_x), then its mirror (the half that stays)."""
    from scipy.spatial import cKDTree

    rest = np.asarray(rest, float)
    moving = np.flatnonzero(rest[:, 0] > centre_x + tol)
    mirrored = rest[moving].copy()
    mirrored[:, 0] = 2 * centre_x - mirrored[:, 0]
    dist, j = cKDTree(rest).query(mirrored)
    ok = dist < tol * max(1.0, float(np.ptp(rest[:, 0])))
    return np.column_stack([moving[ok], j[ok]]).astype(np.int64)


def fold_distance(
    positions: np.ndarray, start: np.ndarray, pairs: np.ndarray
) -> tuple[float, float, float]:
    """SoftGym's fold measure [m], lower is better: (mean distance of the mirrored pairs, the
    fixed half's mean drift from ``start``, their sum with the drift weighted 1.2)."""
    p = np.asarray(positions, float)
    pair = float(np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=1).mean())
    drift = float(np.linalg.norm(p[pairs[:, 1]] - start[pairs[:, 1]], axis=1).mean())
    return pair, drift, pair + FOLD_DRIFT_WEIGHT * drift


class Raster:
    """A square of the ground plane in COVERAGE_RESOLUTION² cells; each node covers a square of
    side ``footprint`` around its (x, y), as a particle covers its radius in SoftGym."""

    def __init__(self, centre: np.ndarray, half_width: float, footprint: float) -> None:
        self.origin = np.asarray(centre, float)[:2] - half_width
        self.cell = 2 * half_width / COVERAGE_RESOLUTION
        self.reach = max(0, math.ceil(footprint / 2 / self.cell - 0.5))

    def area(self, positions: np.ndarray) -> float:
        """Area of the ground plane under the nodes [m²] (outside the raster: not counted)."""
        n = COVERAGE_RESOLUTION
        ij = np.floor((np.asarray(positions, float)[:, :2] - self.origin) / self.cell)
        ij = ij.astype(np.int64)
        covered = np.zeros((n, n), bool)
        for di in range(-self.reach, self.reach + 1):
            for dj in range(-self.reach, self.reach + 1):
                a, b = ij[:, 0] + di, ij[:, 1] + dj
                inside = (a >= 0) & (a < n) & (b >= 0) & (b < n)
                covered[a[inside], b[inside]] = True
        return float(covered.sum()) * self.cell**2


def normalised_coverage(area: float, start: float, flat: float) -> float:
    """SoftGym's normalised coverage: 0 at the start, 1 flat ((area - start) / (flat - start))."""
    return (area - start) / max(flat - start, 1e-12)
