"""Properties of the procedural topologies, and the paper's Table 1."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from springmesh import ParameterError
from springmesh.topology import LinkKind, beehive, grid, multilayer, resource_stats, surface_area
from springmesh.topology.stats import table1

cells = st.tuples(st.integers(1, 12), st.integers(1, 12))
spacings = st.sampled_from([0.01, 0.1, 0.5, 1.0, 2.5])


def assert_valid(top):
    n = top.n_nodes
    links = top.links
    assert links.min() >= 0 and links.max() < n
    assert np.all(links[:, 0] != links[:, 1]), "self link"
    key = np.sort(links, axis=1)
    assert len(np.unique(key, axis=0)) == len(key), "duplicate link"
    assert top.triangles.size == 0 or (top.triangles.min() >= 0 and top.triangles.max() < n)
    np.testing.assert_allclose(
        top.rest_length,
        np.linalg.norm(top.positions[links[:, 1]] - top.positions[links[:, 0]], axis=1),
    )
    for name in ("positions", "links", "rest_length", "triangles"):
        assert not getattr(top, name).flags.writeable


def triangle_normals_z(top):
    p = top.positions[top.triangles]
    return np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, 2]


@given(cells, spacings, st.sampled_from([4, 8]))
def test_grid_properties(c, s, conn):
    top = grid(c, spacing=s, connectivity=conn)
    nx, ny = c
    assert_valid(top)
    assert top.n_nodes == (nx + 1) * (ny + 1)
    n_straight = nx * (ny + 1) + (nx + 1) * ny
    n_diag = 2 * nx * ny if conn == 8 else 0
    assert top.n_links == n_straight + n_diag
    straight = top.link_kind == LinkKind.STRAIGHT
    np.testing.assert_allclose(top.rest_length[straight], s)
    np.testing.assert_allclose(top.rest_length[~straight], math.sqrt(2) * s)
    np.testing.assert_allclose(top.stiffness_factor[~straight], math.sqrt(2))
    deg = top.degree()
    assert deg.max() <= conn
    interior = ~top.perimeter
    assert np.all(deg[interior] == conn)
    assert np.all(deg[top.perimeter] < conn)
    assert top.perimeter.sum() == 2 * (nx + ny)  # cells >= 1 on both sides
    assert len(top.triangles) == 2 * nx * ny
    assert math.isclose(surface_area(top), nx * ny * s * s, rel_tol=1e-9)
    assert np.all(triangle_normals_z(top) > 0)


@given(cells, spacings)
def test_beehive_paper_properties(c, s):
    top = beehive(c, spacing=s, layout="paper")
    assert_valid(top)
    nx, ny = c
    ix, iy = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1))
    assert top.n_nodes == int(((ix + iy) % 2 == 0).sum())
    if top.n_links:
        np.testing.assert_allclose(top.rest_length, s)
    assert top.degree().max(initial=0) <= 6
    assert np.all(top.degree()[~top.perimeter] == 6)
    # Each triangle is equilateral with side s; areas add up to the covered area.
    assert math.isclose(
        surface_area(top), len(top.triangles) * math.sqrt(3) / 4 * s * s, rel_tol=1e-9
    )
    assert np.all(triangle_normals_z(top) > 0)
    # Closed form of the link count: pairs at offsets (+-1, +1) and (0, +2) inside the box.
    n_links = 0
    exists = (ix + iy) % 2 == 0
    for dx, dy in ((-1, 1), (1, 1), (0, 2)):
        a = exists[max(0, -dy) : ny + 1 - max(0, dy), max(0, -dx) : nx + 1 - max(0, dx)]
        n_links += int(a.sum()) if a.size else 0
    assert top.n_links == n_links


@given(cells, spacings)
def test_beehive_area_covers_grid_area(c, s):
    g, b = grid(c, spacing=s), beehive(c, spacing=s, layout="area")
    assert_valid(b)
    if min(c) >= 4:
        # Closest fill of the same B x H: within a jagged boundary of one spacing.
        assert abs(surface_area(b) - surface_area(g)) < 2 * (c[0] + c[1]) * s * s


@settings(max_examples=40)
@given(
    st.tuples(st.integers(1, 6), st.integers(1, 6)),
    st.integers(1, 4),
    st.sampled_from(["vertical", "vertical+4", "vertical+8"]),
    st.sampled_from([0.5, 1.0, 2.0]),
)
def test_multilayer_grid_properties(c, layers, mode, d):
    top = multilayer(c, layers=layers, separation=d, interlayer=mode)
    assert_valid(top)
    nx, ny = c
    n = (nx + 1) * (ny + 1)
    assert top.n_nodes == layers * n
    in_layer = nx * (ny + 1) + (nx + 1) * ny + 2 * nx * ny
    per_gap = {
        "vertical": n,
        "vertical+4": n + 2 * (nx * (ny + 1) + (nx + 1) * ny),
        "vertical+8": n + 2 * (nx * (ny + 1) + (nx + 1) * ny) + 4 * nx * ny,
    }[mode]
    assert top.n_links == layers * in_layer + (layers - 1) * per_gap
    np.testing.assert_allclose(top.positions[:, 2], -top.layer * d)
    vert = top.link_kind == LinkKind.VERTICAL
    np.testing.assert_allclose(top.rest_length[vert], d)
    diag = top.link_kind == LinkKind.INTERLAYER_DIAGONAL
    lengths = np.round(top.rest_length[diag], 9)
    allowed = {round(math.hypot(1, d), 9), round(math.sqrt(2 + d * d), 9)}
    assert set(lengths) <= allowed
    np.testing.assert_allclose(top.stiffness_factor[diag], top.rest_length[diag] / d)
    # Inter-layer links join adjacent layers only, upper node first.
    inter = vert | diag
    la, lb = top.layer[top.links[inter, 0]], top.layer[top.links[inter, 1]]
    assert np.all(lb == la + 1)
    bound = {"vertical": 8 + 2, "vertical+4": 8 + 2 + 8, "vertical+8": 8 + 2 + 16}[mode]
    assert top.degree().max() <= bound
    assert len(top.triangles) == layers * 2 * nx * ny


def test_multilayer_beehive():
    top = multilayer((6, 6), layers=3, base="beehive")
    assert_valid(top)
    assert top.params["interlayer"] == "vertical+6"
    assert top.degree().max() <= 6 + 2 + 12
    with pytest.raises(ParameterError, match="interlayer"):
        multilayer((6, 6), base="beehive", interlayer="vertical+4")


def test_table1_reproduced():
    g = resource_stats(grid((6, 7)))
    b = resource_stats(beehive((6, 7)))
    assert (g["nodes"], g["links"], g["max_connectivity"]) == (56, 181, 8)
    assert (b["nodes"], b["links"], b["max_connectivity"]) == (28, 63, 6)
    rows = table1()
    assert [r["nodes"] for r in rows[:2]] == [56, 28]
    # The fair comparisons: equal area has more beehive nodes, equal node count matches.
    assert rows[2]["nodes"] > rows[1]["nodes"]
    assert abs(rows[2]["area"] - rows[0]["area"]) < abs(rows[1]["area"] - rows[0]["area"])
    assert rows[3]["nodes"] == 28


def test_sizes_from_b_h_s():
    t = grid(size=(20, 20), spacing=0.5)
    assert t.cells == (40, 40) and t.spacing == 0.5
    t = grid(cells=(20, 20), size=(20, 20))
    assert t.spacing == 1.0
    with pytest.raises(ParameterError, match="size"):
        grid(cells=(20, 10), size=(20, 20))
    with pytest.raises(ParameterError, match="size"):
        grid(size=(20, 20), spacing=0.3)


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: grid((0, 3)), "cells"),
        (lambda: grid((3, 3), spacing=0), "spacing"),
        (lambda: grid((3, 3), spacing=float("nan")), "spacing"),
        (lambda: grid((3, 3), connectivity=6), "connectivity"),
        (lambda: beehive((3, 3), layout="hex"), "layout"),
        (lambda: multilayer((3, 3), layers=0), "layers"),
        (lambda: multilayer((3, 3), separation=-1), "separation"),
        (lambda: grid(), "cells"),
    ],
)
def test_bad_input_names_parameter(call, name):
    with pytest.raises(ParameterError) as e:
        call()
    assert e.value.name == name
    assert name in str(e.value)


def test_with_positions_is_a_new_immutable_topology():
    t = grid((3, 3))
    p = t.positions.copy()
    p[:, 2] += np.linspace(0, 1, len(p))
    t2 = t.with_positions(p)
    assert not t2.equals(t) and t.equals(grid((3, 3)))
    assert np.all(t2.rest_length >= t.rest_length - 1e-12)
    with pytest.raises(ValueError):
        t.positions[0, 0] = 5.0
