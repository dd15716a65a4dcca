"""The tasks' measures against cases whose answer is known."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from springmesh.envs import metrics
from springmesh.topology import grid


def test_a_perfect_fold_measures_the_layers_gap_only():
    top = grid((6, 4), (0.6, 0.4))
    p = top.positions.copy()
    pairs = metrics.mirror_pairs(p, 0.0)
    assert len(pairs) == 3 * 5  # the x > 0 columns, each with its mirror
    folded = p.copy()
    folded[pairs[:, 0]] = p[pairs[:, 1]] + [0.0, 0.0, 0.02]
    pair, drift, total = metrics.fold_distance(folded, p, pairs)
    assert np.isclose(pair, 0.02) and drift == 0 and np.isclose(total, 0.02)
    pair0, _, _ = metrics.fold_distance(p, p, pairs)
    assert np.isclose(pair0, np.mean(2 * p[pairs[:, 0], 0]))


def test_coverage_of_a_flat_sheet_is_its_area_and_a_heap_one_footprint():
    top = grid((10, 10), (0.5, 0.5))
    raster = metrics.Raster(np.zeros(3), 0.5, top.spacing)
    flat = raster.area(top.positions)
    assert abs(flat - 0.55**2) / 0.55**2 < 0.05  # the sheet and half a footprint around it
    heap = raster.area(np.zeros((121, 3)))
    assert abs(heap - top.spacing**2) / top.spacing**2 < 0.25
    assert metrics.normalised_coverage(flat, heap, flat) == 1.0
    assert metrics.normalised_coverage(heap, heap, flat) == 0.0


@given(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2))
def test_coverage_does_not_change_when_the_sheet_moves_inside_the_raster(dx, dy):
    top = grid((8, 8), (0.4, 0.4))
    raster = metrics.Raster(np.zeros(3), 0.8, top.spacing)
    a = raster.area(top.positions)
    b = raster.area(top.positions + [dx, dy, 0.0])
    assert abs(a - b) / a < 0.12  # cells cut at the sheet's edges, no more
