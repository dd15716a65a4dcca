"""Measurements as pure functions of state arrays."""

import numpy as np
import pytest

import springmesh as sm
from springmesh import measure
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


def test_max_speed_leaves_out_the_skipped_rows_and_keeps_a_nan():
    v = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 12.0], [1.0, 0.0, 0.0]])
    assert measure.max_speed(v) == 12.0
    assert measure.max_speed(v, np.array([False, True, False])) == 5.0
    assert measure.max_speed(v, np.ones(3, bool)) == 0.0 and measure.max_speed(v[:0]) == 0.0
    v[2, 1] = np.nan
    assert np.isnan(measure.max_speed(v))


def test_check_state_sees_a_nan_in_an_object_as_a_blow_up():
    """The nodes' and the objects' speeds are taken apart: a NaN in either is a blow-up."""
    import dataclasses

    from springmesh import engines
    from springmesh.errors import SimulationError
    from springmesh.rest import check_state
    from springmesh.scene import Box, Scene

    sim = engines.build(Scene(sm.grid((2, 2)), sm.Material(), (Box(edge=0.5, mass=1.0),)), "msd")
    assert check_state(sim) == 0.0
    s = sim.state()
    bad = np.array(s.object_velocities)
    bad[0, 0] = np.nan

    class Broken:
        scene = sim.scene

        def state(self):
            return dataclasses.replace(s, object_velocities=bad)

    with pytest.raises(SimulationError, match="blew up"):
        check_state(Broken())
