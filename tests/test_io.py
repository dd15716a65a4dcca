"""File formats: OBJ/PLY surfaces, lossless JSON/NPZ descriptions, templates."""

import json

import numpy as np
import pytest
import trimesh

from springmesh import ParameterError, io
from springmesh.topology import beehive, grid, multilayer

TOPOLOGIES = [
    grid((4, 3)),
    grid((3, 3), connectivity=4, spacing=0.1),
    beehive((6, 7)),
    beehive((5, 4), layout="area"),
    multilayer((3, 3), layers=3),
    multilayer((4, 4), layers=2, base="beehive"),
]


@pytest.mark.parametrize("top", TOPOLOGIES, ids=repr)
@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_description_round_trip(tmp_path, top, suffix):
    path = io.export(top, tmp_path / f"t{suffix}")
    back = io.load(path)
    assert back.equals(top)
    assert back.params == top.params


@pytest.mark.parametrize("top", TOPOLOGIES, ids=repr)
@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_surface_mesh_round_trip(tmp_path, top, suffix):
    path = io.export(top, tmp_path / f"t{suffix}")
    mesh = trimesh.load(path, process=False)
    np.testing.assert_allclose(mesh.vertices, top.positions, atol=1e-6)
    np.testing.assert_array_equal(mesh.faces, top.triangles)


def test_export_simulated_positions(tmp_path):
    top = grid((3, 3))
    p = top.positions + [0, 0, -0.5]
    io.export(top, tmp_path / "s.ply", positions=p)
    mesh = trimesh.load(tmp_path / "s.ply", process=False)
    np.testing.assert_allclose(mesh.vertices[:, 2], -0.5, atol=1e-6)


def test_bad_suffix(tmp_path):
    with pytest.raises(ParameterError, match="suffix"):
        io.export(grid((2, 2)), tmp_path / "x.stl")


def test_atomic_write_leaves_no_partial_file(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), io.atomic_open(target) as f:
        f.write("half")
        raise RuntimeError("killed")
    assert target.read_text() == "old"
    assert list(tmp_path.iterdir()) == [target]


def test_template_round_trip(tmp_path):
    top = grid((3, 2))
    p = top.positions + np.array([0.0, 0.0, 0.25])
    io.save_template(tmp_path / "t.json", p)
    back = io.load_template(tmp_path / "t.json")
    np.testing.assert_array_equal(back, p)
    np.testing.assert_array_equal(top.with_positions(back).positions, p)


def test_unity_template_is_converted_to_z_up(tmp_path):
    # Unity is Y-up: a node 2 m above the floor has y = 2 there and z = 2 here.
    data = {"array": [{"x": 1.0, "y": 2.0, "z": 3.0}, {"x": -1.0, "y": 0.0, "z": 0.5}]}
    (tmp_path / "u.json").write_text(json.dumps(data))
    p = io.load_template(tmp_path / "u.json")
    np.testing.assert_array_equal(p, [[1.0, 3.0, 2.0], [-1.0, 0.5, 0.0]])


def test_bad_template(tmp_path):
    (tmp_path / "b.json").write_text('{"something": 1}')
    with pytest.raises(ParameterError, match="template"):
        io.load_template(tmp_path / "b.json")
    with pytest.raises(ParameterError, match="positions"):
        grid((3, 3)).with_positions(np.zeros((3, 3)))


def test_height_colors_gradient():
    c = io.height_colors(np.array([0.0, 0.5, 1.0]))
    assert c[0, 2] == 255 and c[0, 0] == 0  # lowest blue
    assert c[2, 0] == 255 and c[2, 2] == 0  # highest red
