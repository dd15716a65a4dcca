"""The command line: JSON output, exit codes, one-line errors."""

import json
import subprocess
import sys

import pytest

from springmesh.cli import main


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_info_grid_json(capsys):
    code, out, _ = run(capsys, "info", "grid", "--cells", "6", "7", "--json")
    d = json.loads(out)
    assert code == 0
    assert (d["nodes"], d["links"], d["max_connectivity"]) == (56, 181, 8)
    assert d["links_by_kind"] == {"straight": 97, "diagonal": 84}


def test_info_beehive_json(capsys):
    code, out, _ = run(capsys, "info", "beehive", "--cells", "6", "7", "--json")
    d = json.loads(out)
    assert (d["nodes"], d["links"], d["max_connectivity"]) == (28, 63, 6)


def test_info_multilayer(capsys):
    args = ["info", "multilayer", "--cells", "10", "10", "--layers", "3"]
    code, out, _ = run(capsys, *args, "--interlayer", "vertical+4", "--json")
    d = json.loads(out)
    assert code == 0 and d["nodes"] == 363 and d["layers"] == 3
    code, out, _ = run(capsys, *args)
    assert code == 0 and "interlayer_diagonal" in out


def test_export(tmp_path, capsys):
    out_file = tmp_path / "mesh.obj"
    code, out, _ = run(
        capsys,
        "export",
        "grid",
        "--cells",
        "20",
        "20",
        "--size",
        "20",
        "20",
        "--out",
        str(out_file),
    )
    assert code == 0 and out_file.stat().st_size > 0


def test_table1(capsys):
    code, out, _ = run(capsys, "table1", "--json")
    rows = json.loads(out)
    assert code == 0 and rows[0]["links"] == 181 and rows[1]["links"] == 63


@pytest.mark.parametrize(
    "args, needle",
    [
        (["info", "grid", "--cells", "0", "3"], "cells"),
        (["info", "grid"], "cells"),
        (["info", "torus", "--cells", "3", "3"], "kind"),
        (["info", "grid", "--cells", "3"], "--cells"),
        (["info", "grid", "--cells", "3", "3", "--spacing", "-1"], "spacing"),
        (["info", "grid", "--cells", "3", "3", "--bogus"], "bogus"),
        (["export", "grid", "--cells", "2", "2", "--out", "x.stl"], "suffix"),
    ],
)
def test_bad_input_is_one_line_exit_2(capsys, args, needle):
    code, out, err = run(capsys, *args)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in err


def test_help_and_console_script():
    p = subprocess.run(
        [sys.executable, "-m", "springmesh", "info", "--help"], capture_output=True, text=True
    )
    assert p.returncode == 0 and "--cells" in p.stdout
    p = subprocess.run(
        [sys.executable, "-m", "springmesh", "info", "grid", "--cells", "x", "2"],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1


def test_engines_lists_each_engine_with_its_capabilities(capsys):
    from springmesh.engines import ENGINES, engine_module

    code, out, _ = run(capsys, "engines", "--json")
    rows = json.loads(out)
    assert code == 0 and [r["engine"] for r in rows] == list(ENGINES)
    physx = rows[0]
    assert physx["options"] == {"profile": "unity", "spring_joint": "distance"} and physx["version"]
    assert {"runtime-edits", "kinematic-bodies", "tearing"} <= set(physx["capabilities"])
    for row in rows:
        assert row["capabilities"] == list(engine_module(row["engine"]).CAPABILITIES)


def test_msd_is_springmeshs_version_and_names_the_package_it_needs(capsys):
    from importlib.metadata import version

    _, out, _ = run(capsys, "engines", "--json")
    msd = {r["engine"]: r for r in json.loads(out)}["msd"]
    assert msd["version"] == version("springmesh")
    assert (msd["package"], msd["package_version"]) == ("numba", version("numba"))


def test_a_piped_table_is_printed_whole(capsys):
    # Not a terminal (captured, as piped): no row is cut to 80 columns.
    code, out, _ = run(capsys, "engines")
    assert code == 0 and "…" not in out
    assert "contact_impedance=0.95" in out and "numba " in out
    assert "\x1b[" not in out  # no colour codes in a file


def test_simulate_names_its_engine_and_options(capsys):
    code, out, _ = run(
        capsys, "simulate", "grid", "--cells", "3", "3", "--joint", "configurable",
        "--cube-mass", "0.5", "--engine-option", "profile=accurate", "--max-time", "2", "--json",
    )  # fmt: skip
    d = json.loads(out)
    assert code == 0
    assert d["engine"] == "physx" and d["engine_options"] == {
        "profile": "accurate",
        "spring_joint": "distance",
    }
    assert d["contact_force"] > 0 and d["d_mean"] > 0


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--engine", "bullet"], "engine"),
        (["--engine-option", "iterations=3"], "iterations"),
        (["--engine-option", "profile=fast"], "profile"),
        (["--profile", "accurate"], "--engine-option profile="),  # an engine's option now
        (["--engine-option", "novalue"], "--engine-option"),
        (["--material", "joint=rope"], "joint"),
    ],
)
def test_simulate_refuses_bad_engine_and_material_options(capsys, args, needle):
    code, _, err = run(capsys, "simulate", "grid", "--cells", "2", "2", *args)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and needle in lines[0]


def test_help_keeps_the_units(capsys):
    code, out, _ = run(capsys, "simulate", "--help")
    assert code == 0
    for unit in ("[m]", "[kg]", "[s]", "[N/m]"):
        assert unit in out


@pytest.mark.parametrize("value", ["nan", "-5", "inf"])
def test_simulate_refuses_a_bad_cube(capsys, value):
    for option in ("--cube-mass", "--cube-edge"):
        code, _, err = run(capsys, "simulate", "grid", "--cells", "2", "2", option, value)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and option.strip("-").replace("-", "_") in lines[0]


def test_json_output_is_standard_json(capsys):
    from springmesh.cli.output import emit

    emit({"a": float("nan"), "b": [1.0, float("inf")], "c": {"d": -float("inf")}}, True)
    out = capsys.readouterr().out
    d = json.loads(out, parse_constant=lambda c: pytest.fail(f"non-standard JSON: {c}"))
    assert d == {"a": None, "b": [1.0, None], "c": {"d": None}}
