"""springmesh bench: the engines timed on one workload, in the same run."""

import json

import pytest

from springmesh import bench, engines
from springmesh.cli import main
from springmesh.errors import ParameterError


def test_every_engine_is_timed_on_every_case_with_its_ratio_to_the_first():
    names = [e for e in engines.ENGINES if engines.available(e)]
    rows = bench.run("grids", names, steps=2, cells=[3])
    assert [(r["case"], r["engine"]) for r in rows] == [
        (f"3x3 {j}", e) for j in ("spring", "configurable") for e in names
    ]
    for r in rows:
        assert r["steps/s"] > 0 and r["build [s]"] >= 0
    firsts = rows[:: len(names)]
    assert all(r["ratio"] == 1.0 for r in firsts)
    second = rows[1]
    assert second["ratio"] == pytest.approx(second["steps/s"] / rows[0]["steps/s"], abs=5e-4)


def test_bench_command_prints_standard_json(capsys):
    args = ["bench", "--workload", "grids", "--cells", "3", "--steps", "2", "--engine", "msd"]
    assert main([*args, "--engine-option", "msd:tolerance=1e-5", "--all-cores", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["workload"] == "grids" and len(out["rows"]) == 2
    assert {r["engine"] for r in out["rows"]} == {"msd"}


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--workload", "fast"], "workload"),
        (["--engine", "havok"], "engine"),
        (["--steps", "0"], "steps"),
        (["--engine-option", "tolerance=1"], "ENGINE:KEY=VALUE"),
        (["--engine", "msd", "--engine-option", "physx:profile=accurate"], "not benchmarked"),
        (["--engine", "msd", "--engine-option", "msd:nope=1"], "nope"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, args, needle):
    assert main(["bench", "--all-cores", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and needle in err


def test_no_engine_is_refused():
    with pytest.raises(ParameterError, match="engines"):
        bench.run("grids", [], steps=1, cells=[2])


def test_an_engine_is_timed_in_its_variants_side_by_side():
    variants = [("msd", {}), ("msd", {"tolerance": 1e-4})]
    rows = bench.run("grids", steps=2, cells=[3], variants=variants)
    assert [r["engine"] for r in rows[:2]] == ["msd", "msd:tolerance=0.0001"]
    assert rows[0]["ratio"] == 1.0 and rows[1]["ratio"] > 0


def test_the_batch_workload_counts_node_steps_on_one_and_two_cores():
    rows = bench.run("batch", ["msd"], steps=2, cells=[3])
    cores = 2 if len(bench._cpus()) >= 2 else 1
    assert [r["case"] for r in rows] == ["3 scenes, 1 core", "3 scenes, 2 cores"][:cores]
    for r in rows:
        assert r["node-steps/s"] == pytest.approx(r["steps/s"] * 441)  # 21 x 21 nodes


def test_the_env_workload_counts_env_steps_and_node_steps():
    rows = bench.run("env", ["msd"], steps=2, cells=[2])
    cores = 2 if len(bench._cpus()) >= 2 else 1
    assert [r["case"] for r in rows] == ["2 scenes, 1 core", "2 scenes, 2 cores"][:cores]
    for r in rows:
        per_env_step = r["physics steps per env step"] * 121  # 11 x 11 nodes
        assert r["node-steps/s"] == pytest.approx(r["steps/s"] * per_env_step)


def test_bench_variants_on_the_command_line(capsys):
    args = ["bench", "--workload", "grids", "--cells", "3", "--steps", "2", "--all-cores"]
    assert main([*args, "--engine", "msd", "--engine", "msd:rtol=0.001", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["engine"] for r in out["rows"]][:2] == ["msd", "msd:rtol=0.001"]
