"""Measurements as pure functions of state arrays."""

import numpy as np

import springmesh as sm
from springmesh.measure import intact_triangles


def test_the_surface_opens_where_links_tear():
    top = sm.grid((2, 2))
    assert intact_triangles(top.triangles, top.links, None).all()
    broken = np.zeros(top.n_links, bool)
    centre = int(np.argmin(np.linalg.norm(top.positions, axis=1)))
    broken[(top.links == centre).any(axis=1)] = True  # every link of the centre node
    keep = intact_triangles(top.triangles, top.links, broken)
    touches = (top.triangles == centre).any(axis=1)
    np.testing.assert_array_equal(keep, ~touches)  # every triangle at the centre is gone
    assert keep.any()
