"""Bad input at the boundaries (the hardening issue's examples): one clear error naming the
parameter, before anything is allocated; never a traceback or a wrong answer."""

import contextlib
import dataclasses
import os
from decimal import Decimal

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import springmesh as sm
from springmesh import topology as tp
from springmesh.cli import main
from springmesh.errors import ParameterError
from springmesh.scene import Box, Ground, Scene, Sphere

# The longer campaign: SPRINGMESH_FUZZ_EXAMPLES=10000 (docs/validation.md).
_CAMPAIGN = settings(max_examples=int(os.environ.get("SPRINGMESH_FUZZ_EXAMPLES", "100")))


@contextlib.contextmanager
def _small_node_limit():
    """SPRINGMESH_MAX_NODES at 5,000 for the block: the properties are about the limit's
    message, not the machine's memory."""
    old = os.environ.get("SPRINGMESH_MAX_NODES")
    os.environ["SPRINGMESH_MAX_NODES"] = "5000"
    try:
        yield
    finally:
        if old is None:
            del os.environ["SPRINGMESH_MAX_NODES"]
        else:
            os.environ["SPRINGMESH_MAX_NODES"] = old


def _one_line_exit_2(capsys, args, needle):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and needle in err, err
    return err


@pytest.mark.parametrize(
    "args, needle",
    [
        (["info", "grid", "--cells", "100000", "100000"], "SPRINGMESH_MAX_NODES"),
        (["info", "grid", "--cells", "8", "99999999999999999999"], "more than the limit"),
        (["info", "multilayer", "--cells", "2", "2", "--layers", "99999999999999999999"],
         "layers"),
        (["info", "multilayer", "--cells", "3", "10", "--separation", "1e300"], "separation"),
        (["info", "grid", "--size", "1e308", "1e308", "--spacing", "1e-308"], "size"),
        (["simulate", "grid", "--cells", "2", "2", "--material", 'layer_increment="top"'],
         "layer_increment"),
        (["simulate", "grid", "--cells", "2", "2", "--material", 'c="2"'], "invalid c='2'"),
        (["simulate", "grid", "--cells", "2", "2", "--material", "k=true"], "invalid k=True"),
    ],
)  # fmt: skip
def test_the_issues_examples_are_one_line_and_exit_2(capsys, args, needle):
    _one_line_exit_2(capsys, args, needle)


def test_the_node_limit_is_checked_before_allocation_and_can_be_raised(monkeypatch):
    monkeypatch.setenv("SPRINGMESH_MAX_NODES", "20")
    with pytest.raises(ParameterError, match="25 nodes, more than the limit of 20"):
        tp.grid((4, 4))
    with pytest.raises(ParameterError, match="layers"):
        tp.multilayer((2, 2), layers=3)  # 27 nodes in all, 9 a layer
    monkeypatch.setenv("SPRINGMESH_MAX_NODES", "25")
    assert tp.grid((4, 4)).n_nodes == 25
    monkeypatch.setenv("SPRINGMESH_MAX_NODES", "many")
    with pytest.raises(ParameterError, match="SPRINGMESH_MAX_NODES"):
        tp.grid((1, 1))


def test_layer_numbers_do_not_wrap_past_32767_layers():
    top = tp.multilayer((1, 1), layers=40_000)
    assert top.layer.max() == 39_999 and top.layer.dtype == np.int32
    assert tp.resource_stats(top, "top")["colliders"] == 4  # int16 wrapped round to 8


@pytest.mark.parametrize(
    "field, value",
    [("c", "2"), ("k", True), ("k", Decimal(1)), ("friction", 1j), ("layer_increment", "top"),
     ("node_mass", b"1"), ("tolerance", float("nan")), ("k", float("inf"))],
)  # fmt: skip
def test_material_numbers_are_real_numbers(field, value):
    with pytest.raises(ParameterError, match=field):
        sm.Material(**{field: value})


def test_material_stores_plain_floats():
    m = sm.Material(k=2**63, c=np.float32(0.5), node_mass=np.int64(1))
    assert type(m.k) is float and m.k == 2.0**63 and type(m.c) is float
    k, _ = m.link_coefficients(tp.grid((1, 1)))  # an int this big once failed in numpy
    assert np.isfinite(k).all()


_NUMBERS = ("k", "c", "node_mass", "friction", "tolerance", "limit_factor", "layer_increment")
_ANYTHING = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-(2**70), 2**70),
    st.text(max_size=4), st.booleans(), st.complex_numbers(), st.none(),
)  # fmt: skip


@_CAMPAIGN
@given(st.dictionaries(st.sampled_from(_NUMBERS), _ANYTHING, max_size=3))
def test_material_is_valid_or_refused_by_name(values):
    try:
        m = sm.Material(**values)
    except ParameterError as e:
        assert e.name in values or e.name == "layer_increment"
        return
    for f in dataclasses.fields(m):
        v = getattr(m, f.name)
        if isinstance(v, float):
            assert np.isfinite(v)
    try:
        k, c = m.link_coefficients(tp.grid((1, 1)))
    except ParameterError as e:  # finite, but too large once scaled by the mesh's factors
        assert e.name in ("k", "c") and "too large" in str(e)
        return
    assert np.isfinite(k).all() and (k > 0).all() and np.isfinite(c).all()


@pytest.mark.parametrize(
    "where, needle",
    [("folder.obj", "is a folder"), ("missing/x.obj", "does not exist"),
     ("a_file/x.obj", "is not a folder"), ("x" * 300 + ".obj", "longer than 255 bytes"),
     ("x.stl", "suffix must be one of")],
)  # fmt: skip
def test_output_paths_are_checked_before_anything_is_built(tmp_path, capsys, where, needle):
    (tmp_path / "folder.obj").mkdir()
    (tmp_path / "a_file").write_text("")
    out = str(tmp_path / where)
    _one_line_exit_2(capsys, ["export", "grid", "--cells", "2", "2", "--out", out], needle)
    # simulate finds it before the run, not after (a run of 60 s would come first).
    args = ["simulate", "grid", "--cells", "30", "30", "--cube-mass", "1", "--out", out]
    _one_line_exit_2(capsys, args, needle)
    assert not (tmp_path / "missing").exists()  # nothing made behind the user's back


def test_a_write_the_system_refuses_is_one_clear_error(tmp_path, monkeypatch):
    import tempfile

    from springmesh import io

    def full(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(tempfile, "mkstemp", full)
    with pytest.raises(ParameterError, match="cannot be written: No space left on device"):
        io.atomic_write_text(tmp_path / "x.json", "{}")


@pytest.mark.parametrize("name", ["/tmp/x.png", "../x.png", "sub/x.png", "..", ""])
def test_viewer_captures_stay_in_the_output_folder(tmp_path, name):
    from springmesh.viewer.capture import Capture

    cap = Capture(tmp_path / "captures")
    with pytest.raises(ParameterError, match="must be a file name"):
        cap.path(name, name_only=True)  # the panel's (perhaps a remote user's)
    assert cap.path("shot.png", name_only=True) == tmp_path / "captures" / "shot.png"
    assert cap.path(tmp_path / "cli.png") == tmp_path / "cli.png"  # the command line's


def _topology_file(tmp_path, suffix=".json"):
    from springmesh import io

    path = tmp_path / f"t{suffix}"
    io.export(tp.grid((2, 2)), path)
    return path


def test_a_template_of_another_grid_shape_is_refused_with_its_shape(tmp_path, capsys):
    # The original's template4_10X30.json case: 341 nodes fit --cells 30 10 by count only.
    from springmesh import io

    io.save_template(tmp_path / "t.json", tp.grid((10, 30), size=(5, 15)).positions)
    args = ["export", "grid", "--cells", "30", "10", "--size", "15", "5", "--template"]
    err = _one_line_exit_2(capsys, [*args, str(tmp_path / "t.json"), "--out",
                                    str(tmp_path / "x.obj")], "11 x 31 nodes")  # fmt: skip
    assert "--cells 10 30" in err
    args = ["export", "grid", "--cells", "10", "30", "--size", "5", "15", "--template"]
    assert main([*args, str(tmp_path / "t.json"), "--out", str(tmp_path / "x.obj")]) == 0


@pytest.mark.parametrize(
    "content, needle",
    [(b"\x00\xff\xfe binary", "not a text"), (b"[" * 100_000, "nested too deeply"),
     (b"{not json", "not valid JSON"), (b'{"positions": [[1, 2, 3]]}', "springmesh template"),
     (b'{"format": "springmesh.template/1", "positions": [[1, 2], [3, 4], [5, 6]]}',
      "[x, y, z]"),
     (b'{"format": "springmesh.template/1", "positions": [[true, 2, 3]]}', "[x, y, z]"),
     (b'{"format": "springmesh.template/1", "positions": [["1", 2, 3]]}', "[x, y, z]"),
     (b'{"array": [{"x": 1, "y": "abc", "z": 0}]}', "Unity entries"),
     (b'{"array": [{"x": 1, "z": 0}]}', "Unity entries")],
)  # fmt: skip
def test_bad_templates_are_one_error_naming_the_file(tmp_path, content, needle):
    from springmesh import io

    path = tmp_path / "t.json"
    path.write_bytes(content)
    with pytest.raises(ParameterError, match="template") as e:
        io.load_template(path)
    assert needle in str(e.value)


def _edit_json(path, **changes):
    import json

    d = json.loads(path.read_text())
    for key, value in changes.items():
        if isinstance(value, dict):
            d[key].update(value)
        else:
            d[key] = value
    path.write_text(json.dumps(d))


@pytest.mark.parametrize(
    "changes, needle",
    [({"links": {"data": [0, 99] * 20}}, "links"),
     ({"links": {"data": [-1, 1] * 20}}, "links"),
     ({"links": {"data": [0.5, 1] * 20}}, "links"),
     ({"positions": {"data": [float("nan")] * 27}}, "positions"),
     ({"positions": {"data": [True] * 27}}, "positions"),
     ({"spacing": -1.0}, "spacing"), ({"link_kind": {"data": [7] * 20}}, "link_kind"),
     ({"n_layers": 0}, "n_layers"), ({"kind": "torus"}, "kind"),
     ({"positions": {"data": [1, 2] * 9, "shape": [9, 2]}}, "positions"),
     ({"positions": {"data": [1] * 5}}, "positions"),
     ({"cells": [2]}, "cells"), ({"format": "other"}, "format")],
)  # fmt: skip
def test_a_damaged_topology_json_is_refused_by_field(tmp_path, changes, needle):
    from springmesh import io

    path = _topology_file(tmp_path)
    _edit_json(path, **changes)
    with pytest.raises(ParameterError, match="file") as e:
        io.load(path)
    assert needle in str(e.value)


def test_damaged_and_oversized_npz_are_refused_before_inflating(tmp_path, monkeypatch):
    import zipfile

    from springmesh import io

    path = _topology_file(tmp_path, ".npz")
    assert io.load(path).n_nodes == 9
    data = path.read_bytes()
    for cut in (10, len(data) // 2, len(data) - 5):
        (tmp_path / "cut.npz").write_bytes(data[:cut])
        with pytest.raises(ParameterError, match="file"):
            io.load(tmp_path / "cut.npz")
    bomb = tmp_path / "bomb.npz"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("positions.npy", b"\0" * 50_000_000)  # 50 MB of zeros: 50 kB on disk
    monkeypatch.setenv("SPRINGMESH_MAX_NODES", "1000")  # so the cap is 400 kB
    with pytest.raises(ParameterError, match="inflates to 50,000,000 bytes"):
        io.load(bomb)


def test_the_viewer_serves_this_machine_unless_told_otherwise(capsys):
    from springmesh.cli.view import is_loopback

    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.0.2.1")
    _one_line_exit_2(capsys, ["view", "--host", "0.0.0.0", "--steps", "1"], "--allow-remote")


def test_a_taken_port_is_an_error_not_a_silent_move(capsys):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        args = ["view", "--port", str(port), "--steps", "1"]
        _one_line_exit_2(capsys, args, "is taken")


def test_the_viewer_panel_cannot_ask_for_a_huge_mesh():
    from springmesh.viewer.config import ViewerConfig

    with pytest.raises(ParameterError, match="the viewer draws at most"):
        ViewerConfig(cells=(2000, 2000), size=None).topology()
    with pytest.raises(ParameterError, match="the viewer draws at most"):
        ViewerConfig(kind="multilayer", cells=(200, 200), size=None, layers=10).topology()


def test_a_divergence_names_its_cause_in_readable_numbers():
    from springmesh.rest import stability_hint
    from springmesh.scene import Scene

    # The largest coefficients a material takes (MAX_COEFFICIENT, 1e100): beyond, refused.
    stiff = stability_hint(Scene(tp.grid((2, 2)), sm.Material(k=1e100)))
    assert "1.19e+49" in stiff and len(stiff) < 300
    damped = stability_hint(Scene(tp.grid((2, 2)), sm.Material(c=1e100)))
    assert "dt*c_max/m = 1.41e+100" in damped
    with pytest.raises(ParameterError, match="k=1e.300: must be at most 1e.100"):
        sm.Material(k=1e300)
    assert "c_max" not in stability_hint(Scene(tp.grid((2, 2)), sm.Material()))


_NUM = st.one_of(
    st.integers(-5, 40).map(str), st.sampled_from(["nan", "inf", "-inf", "1e308", "0", "abc",
                                                   "1e-308", "99999999999999999999", "", "2.5"]),
    st.floats(allow_nan=False, allow_infinity=False, width=32).map(repr),
)  # fmt: skip
_OPTION = st.one_of(
    st.tuples(st.sampled_from(["--cells", "--size"]), _NUM, _NUM),
    st.tuples(st.sampled_from(["--spacing", "--connectivity", "--layers", "--separation",
                               "--diagonal-factor"]), _NUM),
    st.tuples(st.sampled_from(["--layout", "--interlayer", "--base", "--colliders"]),
              st.sampled_from(["paper", "area", "vertical", "vertical+4", "grid", "beehive",
                               "top", "all", "x", ""])),
)  # fmt: skip


@_CAMPAIGN
@given(
    st.sampled_from(["info grid", "info beehive", "info multilayer", "table1"]),
    st.lists(_OPTION, max_size=4),
)
def test_cli_property_exit_0_with_standard_json_or_one_line_exit_2(command, options):
    import contextlib
    import io as stdio
    import json

    if command == "table1":
        options = [o for o in options if o[0] in ("--cells", "--spacing")]
    args = [*command.split(), *(x for o in options for x in o), "--json"]
    out, err = stdio.StringIO(), stdio.StringIO()
    with _small_node_limit(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(args)
    if code == 0:
        json.loads(out.getvalue(), parse_constant=lambda c: pytest.fail(f"not JSON: {c}"))
        assert err.getvalue() == ""
    else:
        assert code == 2, (args, err.getvalue())
        lines = err.getvalue().strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("springmesh: error:"), (args, lines)


@pytest.mark.parametrize(
    "make, needle",
    [(lambda: tp.grid(cells=5), "cells"), (lambda: tp.grid(cells="55"), "cells"),
     (lambda: Scene(tp.grid((2, 2)), material="mat"), "material"),
     (lambda: Scene("grid", sm.Material()), "topology"),
     (lambda: Ground(height=float("nan")), "height"),
     (lambda: Ground(friction=-5), "friction"),
     (lambda: Scene(tp.grid((2, 2)), pins=np.array([0.5, 1.7])), "pins"),
     (lambda: Box(edge="1"), "edge"), (lambda: Box(edge=(1, 2)), "edge"),
     (lambda: Box(mass=True), "mass"), (lambda: Sphere(radius="0.5"), "radius"),
     (lambda: Box(bounciness=2), "bounciness"), (lambda: Box(name=3), "name")],
)  # fmt: skip
def test_scene_parts_refuse_what_would_fail_later(make, needle):
    with pytest.raises(ParameterError, match=needle):
        make()


_SIM_OPTION = st.one_of(
    st.tuples(st.just("--cells"), st.integers(-1, 4).map(str), st.integers(-1, 4).map(str)),
    st.tuples(st.sampled_from(["--k", "--c", "--node-mass", "--radius", "--friction",
                               "--cube-mass", "--cube-edge", "--max-time", "--rest-speed",
                               "--hold"]), _NUM),
    st.tuples(st.sampled_from(["--joint", "--spring-model", "--fixed", "--engine"]),
              st.sampled_from(["spring", "configurable", "unity", "axial", "perimeter", "none",
                               "edge-xmin", "physx", "msd", "mujoco", "havok", ""])),
    st.tuples(st.just("--material"), st.sampled_from(
        ["k=5", 'c="2"', "tolerance=-1", "layer_increment=1", "break_force=1e-9", "nope=1",
         "node_gravity=true", "node_gravity=2", "friction=null", "k"])),
    st.tuples(st.just("--engine-option"), st.sampled_from(
        ["profile=accurate", "profile=fast", "substeps=0", "tolerance=1e-5", "x=1"])),
)  # fmt: skip


@_CAMPAIGN
@given(st.lists(_SIM_OPTION, max_size=4), st.sampled_from(["x.json", "x.stl", "", "d/x.obj"]))
def test_simulate_property_exit_0_with_standard_json_or_one_line_exit_2(options, out):
    import contextlib
    import io as stdio
    import json
    import tempfile

    args = ["simulate", "grid", "--cells", "2", "2", "--max-time", "0.2"]
    args += [x for o in options for x in o]
    with tempfile.TemporaryDirectory() as tmp:
        if out:
            args += ["--out", os.path.join(tmp, out)]
        stdout, stderr = stdio.StringIO(), stdio.StringIO()
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            code = main([*args, "--json"])
    if code == 0:
        json.loads(stdout.getvalue(), parse_constant=lambda c: pytest.fail(f"not JSON: {c}"))
    else:
        assert code == 2, (args, stderr.getvalue())
        lines = stderr.getvalue().strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("springmesh: error:"), (args, lines)


def _topology_bytes(suffix: str) -> bytes:
    import tempfile

    from springmesh import io

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, f"t{suffix}")
        io.export(tp.multilayer((2, 1), layers=2), path)
        with open(path, "rb") as f:
            return f.read()


_GOOD = {suffix: _topology_bytes(suffix) for suffix in (".json", ".npz")}


@_CAMPAIGN
@given(
    st.sampled_from([".json", ".npz"]),
    st.lists(st.tuples(st.floats(0, 1), st.integers(0, 255)), max_size=6),
    st.floats(0, 1),
)
def test_loader_property_a_damaged_file_is_a_valid_topology_or_one_clear_error(suffix, flips, keep):
    import tempfile

    from springmesh import io

    data = bytearray(_GOOD[suffix])
    for where, byte in flips:  # overwrite bytes, then maybe cut the file short
        data[min(int(where * len(data)), len(data) - 1)] = byte
    data = data[: max(1, int(len(data) * (0.5 + keep / 2)))] if keep < 0.9 else data
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, f"t{suffix}")
        with open(path, "wb") as f:
            f.write(bytes(data))
        try:
            top = io.load(path)
        except ParameterError as e:
            assert path in str(e) and "\n" not in str(e)
            return
    # Accepted: then it is a topology every part of springmesh can use.
    assert np.isfinite(top.positions).all()
    assert top.links.size == 0 or top.links.max() < top.n_nodes
    assert (top.rest_length > 0).all()


def test_a_long_narrow_mesh_by_size_is_not_counted_as_a_square():
    # 1 x 3000 m at 1 m is 6,002 nodes; a per-side check once squared 3,000 and refused it.
    assert tp.grid(size=(1, 3000), spacing=1).n_nodes == 6002
    with pytest.raises(ParameterError, match="more than the limit"):
        tp.grid(size=(1e8, 1e8), spacing=1e-300)  # an inf cell count, refused before round()


# -- the same property on the newer commands: export, material, calibrate, sweep, --fit -------


def _exit_0_json_or_one_line_exit_2(args):
    import contextlib
    import io as stdio
    import json

    out, err = stdio.StringIO(), stdio.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([*args, "--json"])
    if code == 0:
        json.loads(out.getvalue(), parse_constant=lambda c: pytest.fail(f"not JSON: {c}"))
    else:
        assert code == 2, (args, err.getvalue())
        lines = err.getvalue().strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("springmesh: error:"), (args, lines)
    return code


_WORD = st.sampled_from(["grid", "beehive", "multilayer", "spring", "configurable", "torus",
                         "cotton", "foam", "silicone", "velvet", "", "nan"])  # fmt: skip
_CALIBRATE_OPTION = st.one_of(
    st.tuples(st.sampled_from(["--youngs", "--thickness", "--poisson", "--density", "--bending",
                               "--spacing", "--layers"]), _NUM),
    st.tuples(st.sampled_from(["--topology", "--joint", "--preset"]), _WORD),
    st.tuples(st.just("--isotropic")),
)  # fmt: skip


@_CAMPAIGN
@given(st.lists(_CALIBRATE_OPTION, max_size=6))
def test_calibrate_property(options):
    _exit_0_json_or_one_line_exit_2(["calibrate", *(x for o in options for x in o)])


@_CAMPAIGN
@given(st.sampled_from(["grid", "beehive", "multilayer"]), st.lists(_OPTION, max_size=3),
       st.lists(_SIM_OPTION.filter(lambda o: o[0] not in ("--cells", "--cube-mass",
                                                          "--cube-edge", "--max-time",
                                                          "--rest-speed", "--hold")),
                max_size=3),
       st.one_of(st.none(), _NUM))  # fmt: skip
def test_material_property(kind, topology, material, thickness):
    args = ["material", kind, *(x for o in [*topology, *material] for x in o)]
    if thickness is not None:
        args += ["--thickness", thickness]
    with _small_node_limit():
        _exit_0_json_or_one_line_exit_2(args)


@_CAMPAIGN
@given(st.sampled_from(["grid", "beehive", "multilayer"]), st.lists(_OPTION, max_size=3),
       st.sampled_from(["x.obj", "x.ply", "x.json", "x.npz", "x.xml", "x.stl", "", "d/x.obj",
                        "x" * 300 + ".obj"]))  # fmt: skip
def test_export_property(kind, options, name):
    import tempfile

    with _small_node_limit(), tempfile.TemporaryDirectory() as tmp:
        args = ["export", kind, *(x for o in options for x in o), "--out",
                os.path.join(tmp, name)]  # fmt: skip
        _exit_0_json_or_one_line_exit_2(args)


_TOML_VALUE = st.one_of(
    st.integers(-3, 6).map(str), st.sampled_from(["1.5", "-1.0", "nan", "inf", "1e308", "0.0",
                                                  "true", '"axial"', '"grid"', '"msd"', '"x"',
                                                  "[4, 4]", "[1, 2, 3]", "[]", "{}",
                                                  "{ range = [1.0, 2.0], num = 2 }",
                                                  "{ logrange = [0.0, 2.0], num = 2 }",
                                                  "{ uniform = [1.0, 2.0] }",
                                                  '{ choice = ["msd"] }']),
)  # fmt: skip
_TOML_KEY = st.sampled_from(["study.name", "study.samples", "study.seed", "study.measure",
                             "topology.kind", "topology.cells", "topology.layers",
                             "material.k", "material.c", "material.spring_model",
                             "load.mass", "load.edge", "engine.name", "stop.max_time",
                             "stop.speed", "vary.material.k", "vary.load.mass",
                             "vary.engine.name", "vary.topology.cells", "bogus.key"])  # fmt: skip


@settings(max_examples=int(os.environ.get("SPRINGMESH_FUZZ_EXAMPLES", "40")), deadline=None)
@given(st.dictionaries(_TOML_KEY, _TOML_VALUE, max_size=5))
def test_sweep_property_a_study_runs_or_is_refused_in_one_line(entries):
    import tempfile

    tables: dict[str, list[str]] = {}
    for key, value in entries.items():
        section, _, rest = key.partition(".")
        tables.setdefault(section, []).append(f'"{rest}" = {value}')
    # Small and quick whatever is drawn: a few cells, a short run, unless the draw says more.
    base = {"topology": ["cells = [2, 2]"], "stop": ["max_time = 0.2"], "engine": ['name = "msd"']}
    for section, lines in base.items():
        keys = {ln.split("=")[0].strip().strip('"') for ln in tables.get(section, [])}
        tables.setdefault(section, []).extend(ln for ln in lines if ln.split(" =")[0] not in keys)
    text = "\n".join(f"[{s}]\n" + "\n".join(v) for s, v in tables.items()) + "\n"
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "s.toml")
        with open(path, "w") as f:
            f.write(text)
        with _small_node_limit():
            _exit_0_json_or_one_line_exit_2(["sweep", path, "--out", os.path.join(tmp, "o"),
                                             "--backend", "local", "--workers", "1"])  # fmt: skip


@_CAMPAIGN
@given(st.lists(st.lists(st.one_of(_NUM, st.sampled_from(["depth", "force", "#", ""])),
                         min_size=1, max_size=3), max_size=6))  # fmt: skip
def test_fit_property_a_bad_curve_is_one_line(rows):
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "c.csv")
        with open(path, "w") as f:
            f.write("\n".join(",".join(r) for r in rows))
        # Only the file is under test: a curve that reads well would start a fit (seconds).
        from springmesh.calibration.fit import read_curve

        try:
            read_curve(path)
        except ParameterError as e:
            assert "\n" not in str(e)


_VIEW_OPTION = st.one_of(
    st.tuples(st.just("--cells"), _NUM, _NUM),
    st.tuples(st.just("--size"), _NUM, _NUM),
    st.tuples(st.sampled_from(["--spacing", "--layers", "--cube-mass", "--cube-edge", "--port",
                               "--duration", "--steps", "--k", "--c", "--node-mass"]), _NUM),
    st.tuples(st.sampled_from(["--host"]), st.sampled_from(["127.0.0.1", "0.0.0.0", "::1",
                                                            "localhost", "example.org", ""])),
    st.tuples(st.sampled_from(["--grasp"]), st.sampled_from(["robotiq-2f85", "nope", ""])),
    st.tuples(st.sampled_from(["--engine"]), st.sampled_from(["physx", "msd", "mujoco", "x"])),
    st.tuples(st.sampled_from(["--screenshot", "--record"]),
              st.sampled_from(["shot.png", "clip.mp4", "x.jpg", "no/such/dir/x.png", ""])),
)  # fmt: skip


@_CAMPAIGN
@given(st.sampled_from(["grid", "beehive", "multilayer"]), st.lists(_VIEW_OPTION, max_size=4))
def test_view_property_bad_options_are_refused_before_a_server_starts(kind, options):
    """Every option is checked before the viewer's server would start: the property runs
    with the viewer replaced by a stand-in that only records what reached it."""
    import contextlib
    import io as stdio
    import tempfile
    from unittest import mock

    reached = []

    class StandIn:
        def __init__(self, config, **kw):
            reached.append(config)
            raise SystemExit(0)  # what it was given is all this test wants

    with tempfile.TemporaryDirectory() as tmp, _small_node_limit():
        args = ["view", kind, "--port", "0"]
        for o in options:
            if o[0] in ("--screenshot", "--record") and o[1]:
                o = (o[0], os.path.join(tmp, o[1]))
            args += list(o)
        err = stdio.StringIO()
        with mock.patch("springmesh.viewer.app.ViewerApp", StandIn), \
                contextlib.redirect_stderr(err), contextlib.suppress(SystemExit):  # fmt: skip
            code = main(args)
            assert code == 2, (args, err.getvalue())
            lines = err.getvalue().strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("springmesh: error:"), (args, lines)
    for config in reached:  # what reached the viewer builds
        config.scene()


_JSONISH = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-10**20, 10**20), st.floats(),
              st.text(max_size=8), st.sampled_from(["grid", "msd", "axial", "k", "d_mean"])),
    lambda inner: st.one_of(st.lists(inner, max_size=3),
                            st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=12,
)  # fmt: skip
_SECTION = st.sampled_from(["study", "topology", "material", "load", "engine", "stop", "vary"])


@_CAMPAIGN
@given(st.dictionaries(_SECTION, st.one_of(_JSONISH, st.dictionaries(
    st.sampled_from(["name", "measure", "samples", "kind", "cells", "k", "mass", "edge",
                     "options", "max_time", "material.k", "load.mass", "spacing"]),
    _JSONISH, max_size=4)), max_size=4))  # fmt: skip
def test_sweep_parse_property_a_study_or_its_error(data):
    """The Python API under the CLI: any tables give a checked Study or a ParameterError."""
    from springmesh.sweep import parse

    data.setdefault("topology", {"cells": [2, 2]})
    with _small_node_limit():
        try:
            parse(data)
        except ParameterError as e:
            assert "\n" not in str(e)


@_CAMPAIGN
@given(st.dictionaries(st.sampled_from(["youngs", "thickness", "poisson", "density", "bending"]),
                       st.one_of(st.floats(), st.integers(-5, 5), st.text(max_size=3),
                                 st.none(), st.booleans()), max_size=5),
       st.dictionaries(st.sampled_from(["size", "thickness", "cells", "layers", "punch",
                                        "node_mass", "radius_factor"]),
                       st.one_of(st.floats(), st.integers(-5, 100), st.text(max_size=3)),
                       max_size=4))  # fmt: skip
def test_calibration_constructors_property(target, setup):
    from springmesh.calibration import Target
    from springmesh.calibration.fit import Indentation

    for make, kw, base in (
        (Target, target, dict(youngs=1e6, thickness=1e-3, poisson=0.3, density=1e3)),
        (Indentation, setup, {}),
    ):
        try:
            make(**{**base, **kw})
        except ParameterError as e:
            assert "\n" not in str(e)


def test_study_and_curve_files_are_capped_like_topology_files(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("SPRINGMESH_MAX_NODES", "1")  # the cap: 400 bytes a node of the limit
    study, curve = tmp_path / "s.toml", tmp_path / "c.csv"
    study.write_text("# padding\n" * 100 + "[material]\nk = 5.0\n")
    curve.write_text("depth,force\n" + "0.001,1\n" * 100)
    for args in (["sweep", str(study), "--out", str(tmp_path / "o")],
                 ["calibrate", "--fit", str(curve)]):  # fmt: skip
        _one_line_exit_2(capsys, args, "more than 400")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe[material]")
    _one_line_exit_2(capsys, ["sweep", str(tmp_path / "bin.toml"), "--out", str(tmp_path / "o")],
                     "not a text (UTF-8 TOML) file")  # fmt: skip


_ENV_SETTING = st.tuples(
    st.just("--set"),
    st.builds("{}={}".format,
              st.sampled_from(["friction", "horizon", "action_repeat", "keypoints", "squeeze",
                               "hand_speed", "lift", "gripper", "obs_mode", "material", "nope"]),
              st.one_of(_NUM, _WORD, st.sampled_from(['"cotton"', '{"k": -1}', "[1, 2]"]))),
)  # fmt: skip
_ENV_OPTION = st.one_of(
    _ENV_SETTING,
    st.tuples(st.sampled_from(["--policy"]), st.sampled_from(["scripted", "random", "ppo"])),
    st.tuples(st.sampled_from(["--num-envs", "--seed"]), st.integers(-2, 3).map(str)),
)


@settings(max_examples=int(os.environ.get("SPRINGMESH_FUZZ_EXAMPLES", "25")))
@given(st.sampled_from(["ClothCornerLift", "ClothFold", "PadPress", "Nope"]),
       st.lists(_ENV_OPTION, max_size=3))  # fmt: skip
def test_env_run_property(env_id, options):
    # A short episode on a small scene; what the options add must still run or be refused.
    base = ["env", "run", env_id, "--episodes", "1", "--set", "cells=[3,3]"]
    args = base + [x for o in options for x in o] + ["--set", "horizon=2"]
    _exit_0_json_or_one_line_exit_2(args)
