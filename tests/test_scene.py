"""The scene: the one placement rule, pins, and what a scene refuses."""

import numpy as np
import pytest

import springmesh as sm
from springmesh.scene import Box, Scene, Sphere, place_above


def test_objects_are_placed_above_the_mesh_and_each_other():
    top = sm.grid((4, 4), size=(4, 4))
    mat = sm.Material(collider_radius=0.5)
    scene = Scene(top, mat, (Box(edge=1.0), Sphere(radius=0.25), Box(edge=2.0, position=(9, 9, 9))))
    z0, z1 = scene.object_position(0)[2], scene.object_position(1)[2]
    assert z0 == pytest.approx(0.0 + 0.5 + 0.01 + 0.5)  # mesh top + radius + gap + half edge
    assert z1 == pytest.approx(z0 + 0.5 + 0.01 + 0.25)  # on top of the first, same gap
    np.testing.assert_allclose(scene.object_position(2), [9, 9, 9])  # its own position
    np.testing.assert_allclose(scene.object_position(0)[:2], [0, 0], atol=1e-12)


def test_place_above_follows_the_deformed_mesh():
    top = sm.grid((2, 2), size=(2, 2))
    sagged = top.positions - [0.0, 0.0, 0.3]
    p = place_above(sagged, 0.1, Box(edge=0.2), stack_top=None, gap=0.0)
    assert p[2] == pytest.approx(-0.3 + 0.1 + 0.1)
    p = place_above(sagged, 0.1, Box(edge=0.2), stack_top=1.0, gap=0.0)
    assert p[2] == pytest.approx(1.1)


def test_pins_as_indices_or_mask():
    top = sm.grid((2, 2))
    a = Scene(top, pins=[0, 4])
    b = Scene(top, pins=np.isin(np.arange(top.n_nodes), [0, 4]))
    np.testing.assert_array_equal(a.fixed, b.fixed)
    assert a.fixed.sum() == 2
    with pytest.raises(sm.ParameterError, match="pins"):
        Scene(top, pins=[top.n_nodes])


def test_many_auto_placed_objects_stack_in_linear_time():
    top = sm.grid((2, 2), size=(2, 2))
    scene = Scene(top, sm.Material(collider_radius=0.1), tuple(Box(edge=0.2) for _ in range(40)))
    z = [scene.object_position(i)[2] for i in (0, 1, 39)]
    assert z[1] - z[0] == pytest.approx(0.2 + 0.01)
    assert z[2] - z[0] == pytest.approx(39 * (0.2 + 0.01))
