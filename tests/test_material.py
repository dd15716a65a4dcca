import math

import numpy as np
import pytest

from springmesh import Material, ParameterError
from springmesh.topology import LinkKind, grid, multilayer


def test_defaults_follow_the_paper():
    m = Material()
    assert m.k == 10.0 and m.node_mass == 0.01 and not m.node_gravity
    top = grid((4, 4), spacing=0.5)
    k, c = m.link_coefficients(top)
    diag = top.link_kind == LinkKind.DIAGONAL
    np.testing.assert_allclose(k[diag], math.sqrt(2) * 10)
    np.testing.assert_allclose(k[~diag], 10)
    np.testing.assert_allclose(c[diag], math.sqrt(2) * 1.0)
    assert m.radius(top) == 0.5
    assert m.angular_coefficients(top) == pytest.approx((10 * 0.25, 1 * 0.25))
    assert m.fixed_nodes(top).sum() == 16


def test_layer_increment_and_interlayer_stiffness():
    top = multilayer((2, 2), layers=3, separation=1.0)
    m = Material(k=10, k_interlayer=20, layer_increment=5)
    k, _ = m.link_coefficients(top)
    vert = top.link_kind == LinkKind.VERTICAL
    np.testing.assert_allclose(k[vert], 20 + 5 * top.link_layer[vert])
    straight0 = (top.link_kind == LinkKind.STRAIGHT) & (top.link_layer == 0)
    np.testing.assert_allclose(k[straight0], 10)
    bottom = Material(freeze_bottom_layer=True, fixed="none").fixed_nodes(top)
    assert np.array_equal(bottom, top.layer == 2)


def test_edge_pins():
    top = grid((4, 2))
    m = Material(fixed="edge-xmin")
    mask = m.fixed_nodes(top)
    assert mask.sum() == 3
    assert np.all(top.positions[mask, 0] == top.positions[:, 0].min())


@pytest.mark.parametrize(
    "kwargs",
    [
        {"node_mass": -1},
        {"node_mass": float("nan")},
        {"k": 0},
        {"collider_radius": 0},
        {"joint": "hinge"},
        {"spring_model": "linear"},
        {"bounciness": 2},
        {"fixed": "corners"},
        {"max_distance": 0.1, "min_distance": 0.2},
        {"node_gravity": "yes"},
    ],
)
def test_invalid_values_name_the_parameter(kwargs):
    with pytest.raises(ParameterError) as e:
        Material(**kwargs)
    assert e.value.name in kwargs


def test_replace_rejects_unknown():
    with pytest.raises(ParameterError, match="stiffnes"):
        Material().replace(stiffnes=3)
    assert Material.from_dict(Material(k=3).to_dict()) == Material(k=3)
