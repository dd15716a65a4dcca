"""`springmesh sweep`: studies read and checked, expanded, run on a real local Ray (and the
local pool), resumed after a killed driver, failures recorded, lost workers retried."""

import json
import os
import signal
import subprocess
import sys
import time

import pyarrow.parquet as pq
import pytest

from springmesh.cases.backends import run_tasks
from springmesh.cli import main
from springmesh.errors import ParameterError
from springmesh.sweep import case as case_mod
from springmesh.sweep import parse, run_study
from springmesh.sweep.results import summary

ray = pytest.importorskip("ray")

SMALL = """
[study]
name = "small"
measure = ["d_mean", "k_eq", "contact_force", "settle_time", "oracle_rel_err"]

[topology]
kind = "grid"
cells = [4, 4]
size = [8, 8]

[material]
spring_model = "axial"
freeze_rotation = true
friction = 0.0  # the oracle is frictionless

[load]
mass = 1.0
edge = 2.0

[engine]
name = "msd"

[stop]
max_time = 20.0

[vary]
material.k = [5.0, 20.0]
"load.mass" = { range = [1.0, 2.0], num = 2 }
"""


def _study(text=SMALL, **overrides):
    import tomllib

    data = tomllib.loads(text)
    for key, value in overrides.items():
        section, _, name = key.partition("__")
        data.setdefault(section, {})[name] = value
    return parse(data, source=text)


@pytest.fixture(scope="module")
def local_ray():
    """One real local Ray of 2 CPUs for the module (starting one costs seconds)."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


# -- studies ----------------------------------------------------------------------------


def test_a_study_expands_to_the_product_of_its_parameters():
    st = _study()
    cases = st.cases()
    assert len(cases) == st.n_cases() == 4
    assert [c.varied for c in cases] == [
        {"material.k": k, "load.mass": m} for k in (5.0, 20.0) for m in (1.0, 2.0)
    ]
    assert cases[3].inputs["material"]["k"] == 20.0 and cases[3].inputs["load"]["mass"] == 2.0
    assert len({c.id for c in cases}) == 4


def test_ranges_log_ranges_and_seeded_random_samples():
    text = (
        SMALL.split("[vary]")[0]
        + """[vary]
"material.c" = { logrange = [0.1, 10.0], num = 3 }
"material.friction" = { uniform = [0.2, 0.8] }
"material.k" = { loguniform = [1.0, 100.0] }
"""
    )
    st = _study(text, study__samples=5, study__seed=3)
    cases = st.cases()
    assert len(cases) == 15
    assert sorted({c.varied["material.c"] for c in cases}) == pytest.approx([0.1, 1.0, 10.0])
    f = [c.varied["material.friction"] for c in cases]
    k = [c.varied["material.k"] for c in cases]
    assert all(0.2 <= x <= 0.8 for x in f) and all(1.0 <= x <= 100.0 for x in k)
    assert len(set(f)) == 5  # five draws, the same for each value of c
    again = _study(text, study__samples=5, study__seed=3).cases()
    assert [c.id for c in again] == [c.id for c in cases]
    other = _study(text, study__samples=5, study__seed=4).cases()
    assert [c.varied for c in other] != [c.varied for c in cases]


def test_a_case_hash_names_the_computation_however_it_is_written():
    """Defaults spelled out: the same case written with or without them has one hash."""
    plain = _study().cases()[0]
    explicit = _study(material__c=1.0, engine__options={"tolerance": 1e-6}).cases()[0]
    assert plain.id == explicit.id
    assert _study(material__c=2.0).cases()[0].id != plain.id


BAD = [
    ("[material]\nkk = 3\n", "material.kk"),
    ('[vary]\n"material.k" = [1, -2]\n', "vary.material.k = -2"),
    ('[vary]\n"material.k" = {range = [1, 2]}\n', "vary.material.k"),
    ('[vary]\n"material.k" = {uniform = [1, 2]}\n', "study.samples"),
    ('[study]\nmeasure = ["dmean"]\n', "study.measure"),
    ('[topology]\nkind = "grid"\ncells = [5, 5]\nlayers = 3\n', "topology.layers"),
    ('[engine]\nname = "msdx"\n', "engine.name"),
    ('[engine]\nname = "msd"\n[engine.options]\ntolerance = -1\n', "engine.options.tolerance"),
    ('[engine]\nname = "physx"\n[engine.options]\ntolerance = 1\n', "engine.options.tolerance"),
    ("[load]\nmass = -3\n", "load.mass"),
    ("[stop]\nmax_time = 0\n", "stop.max_time"),
    ('[vary]\n"topology.cells" = [[5, 5], [100000, 100000]]\n', "topology.cells"),
    ('[vary]\n"foo.bar" = [1]\n', "vary.foo.bar"),
    ("[studdy]\nname = 1\n", "studdy"),
    ("garbage [", "not valid TOML"),
]


@pytest.mark.parametrize(("text", "needle"), BAD)
def test_a_bad_study_is_refused_naming_its_key_before_anything_runs(tmp_path, capsys, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--backend", "local"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert not out.exists()  # refused before anything was made


def test_bad_backend_options_are_refused(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(SMALL)
    for args, needle in [
        (["--backend", "dask"], "backend"),
        (["--workers", "0"], "workers"),
        (["--backend", "local", "--address", "auto"], "address"),
    ]:
        assert main(["sweep", str(path), "--out", str(tmp_path / "o"), *args]) == 2
        assert needle in capsys.readouterr().err


# -- running ----------------------------------------------------------------------------


def test_a_small_study_end_to_end_on_ray(local_ray, tmp_path):
    st = _study()
    out = tmp_path / "out"
    res = run_study(st, out, workers=2, progress=False)
    assert res["cases"] == res["run"] == 4 and res["reused"] == 0
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["index"] for r in rows] == [0, 1, 2, 3]
    for r, c in zip(rows, st.cases(), strict=True):
        assert r["case"] == c.id and r["material.k"] == c.varied["material.k"]
        assert r["status"] == "settled" and r["engine"] == "msd"
        assert json.loads(r["engine_options"])["tolerance"] == 1e-6
        assert r["springmesh_version"] and r["engine_version"] and r["numpy_version"]
        assert r["contact_force"] == pytest.approx(9.81 * c.varied["load.mass"], rel=0.02)
        assert abs(r["oracle_rel_err"]) < 0.03  # 4 cells: the contact penalties differ
    # The worker's answer is the one a direct run gives, to the solver's tolerance: a Ray
    # worker runs msd's kernels on one thread, and a sum over other threads rounds otherwise.
    direct = case_mod.run(st.cases()[1].inputs)
    assert direct["d_mean"] == pytest.approx(rows[1]["d_mean"], rel=1e-5)
    # Stiffer links sag less; a heavier load sags more.
    assert rows[2]["d_mean"] < rows[0]["d_mean"] < rows[1]["d_mean"]
    csv_lines = (out / "results.csv").read_text().splitlines()
    assert len(csv_lines) == 5 and csv_lines[0].startswith("case,index,status,material.k")
    s = summary(out)
    assert s["status"] == {"settled": 4} and len(s["plots"]) == 2 * 5
    assert all(os.path.getsize(p) > 1000 for p in s["plots"])
    d = next(m for m in s["measurements"] if m["measurement"] == "d_mean")
    assert d["min"] == rows[2]["d_mean"] and d["max"] == max(r["d_mean"] for r in rows)
    # A rerun computes nothing.
    again = run_study(st, out, progress=False)
    assert again["reused"] == 4 and again["run"] == 0


def _raise_on_stiff(inputs):
    if inputs["material"]["k"] > 10:
        raise RuntimeError("a stiff case broke")
    return {"status": "settled", "reason": "settled", "d_mean": inputs["material"]["k"]}


@pytest.mark.parametrize("backend", ["ray", "local"])
def test_a_task_that_raises_is_recorded_and_the_study_completes(local_ray, tmp_path, backend):
    st = _study()
    out = tmp_path / "out"
    res = run_study(st, out, backend=backend, workers=2, progress=False, task=_raise_on_stiff)
    assert res["status"] == {"settled": 2, "failed": 2}
    rows = pq.read_table(out / "results.parquet").to_pylist()
    for r in rows:
        if r["material.k"] > 10:
            assert r["status"] == "failed" and "RuntimeError: a stiff case broke" in r["reason"]
            assert r["d_mean"] is None
        else:
            assert r["status"] == "settled" and r["d_mean"] == r["material.k"]
    # The failure is the case's answer (it would fail the same way again): kept.
    again = run_study(st, out, backend=backend, progress=False, task=_raise_on_stiff)
    assert again["reused"] == 4


def test_a_worker_killed_mid_task_is_retried(local_ray, tmp_path):
    marks = tmp_path / "attempts"
    marks.mkdir()

    def die_once(item):
        attempt = sum(p.startswith(f"{item}-") for p in os.listdir(marks))
        (marks / f"{item}-{attempt}").write_text(str(os.getpid()))
        if item == 2 and attempt == 0:
            os.kill(os.getpid(), signal.SIGKILL)  # the worker process dies mid-task
        return item * 10

    got, errors = {}, {}
    run_tasks(die_once, [0, 1, 2, 3], got.__setitem__, errors.__setitem__, workers=1)
    assert got == {0: 0, 1: 10, 2: 20, 3: 30} and errors == {}
    assert sorted(os.listdir(marks)) == ["0-0", "1-0", "2-0", "2-1", "3-0"]
    # The retry ran in another process: the first one was dead.
    assert (marks / "2-0").read_text() != (marks / "2-1").read_text()


def test_a_worker_that_dies_twice_is_reported_and_the_run_goes_on(local_ray):
    def always_die(item):
        if item == 1:
            os.kill(os.getpid(), signal.SIGKILL)
        return item

    got, errors = {}, {}
    run_tasks(always_die, [0, 1, 2], got.__setitem__, errors.__setitem__, workers=2)
    assert got == {0: 0, 2: 2} and errors[1].startswith("worker lost")


def test_a_killed_driver_resumes_without_recomputing(local_ray, tmp_path):
    study = tmp_path / "study.toml"
    study.write_text(SMALL.replace("[5.0, 20.0]", "[5.0, 10.0, 20.0]"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "springmesh", "sweep", str(study), "--out", str(out),
           "--workers", "1", "--no-progress"]  # fmt: skip
    proc = subprocess.Popen(cmd, start_new_session=True, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not list((out / "cases").glob("*.json")) and time.monotonic() < deadline:
            assert proc.poll() is None, "the driver ended before it was killed"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and the Ray it started
        proc.wait()
    done = {p.name: p.read_bytes() for p in (out / "cases").glob("*.json")}
    assert 1 <= len(done) < 6
    assert not (out / "results.parquet").exists()  # killed: the table was never written
    res = run_study(parse_file(study), out, progress=False)
    assert res["reused"] == len(done) and res["run"] == 6 - len(done)
    for name, data in done.items():  # nothing that finished was recomputed or rewritten
        assert (out / "cases" / name).read_bytes() == data
    assert not [p for p in (out / "cases").iterdir() if p.suffix != ".json"]
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert len(rows) == 6 and {r["status"] for r in rows} == {"settled"}


def parse_file(path):
    from springmesh.sweep import load

    return load(path)


def test_a_study_on_the_cli_and_its_summary(tmp_path, capsys):
    study = tmp_path / "study.toml"
    study.write_text(SMALL.replace('"load.mass" = { range = [1.0, 2.0], num = 2 }', ""))
    out = tmp_path / "out"
    args = ["sweep", str(study), "--out", str(out), "--backend", "local", "--json"]
    assert main(args) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["cases"] == 2 and res["status"] == {"settled": 2}
    assert main(["sweep", "--summary", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["varied"] == ["material.k"] and len(s["plots"]) == 5
    assert main(["sweep", "--summary", str(tmp_path)]) == 2
    assert "not a sweep folder" in capsys.readouterr().err
    # A driver killed with -9 writes no tables: the summary is built from the case records
    # there are, and says how many of how many.
    (out / "results.parquet").unlink()
    (out / "results.csv").unlink()
    first = sorted((out / "cases").glob("*.json"))[0]
    first.unlink()
    assert main(["sweep", "--summary", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s["cases"], s["of"], s["status"]) == (1, 2, {"settled": 1})
    assert "1 of 2 cases have a record" in s["note"]
    assert main(["sweep", "--summary", str(out)]) == 0
    text = capsys.readouterr().out
    assert "1 of 2" in text and "note: 1 of 2 cases" in text


def test_reproduce_runs_on_ray_with_the_same_records(local_ray, tmp_path):
    from springmesh.reproduce import protocol
    from springmesh.reproduce.protocol import Case

    cases = [Case("sj-axial", 3, 1.0, 2.0, engine="msd"), Case("cj", 3, 1.0, 2.0, engine="msd")]
    rows = protocol.run_cases(cases, tmp_path, workers=2, progress=False, backend="ray")
    assert [r["id"] for r in rows] == [c.id for c in cases]
    assert all(r["settled"] for r in rows)
    local = protocol.run_cases(cases, tmp_path / "local", workers=1, progress=False)
    assert [r["d_mean"] for r in local] == pytest.approx([r["d_mean"] for r in rows], rel=1e-5)


def test_the_studies_sources_are_checked():
    with pytest.raises(ParameterError, match="study.samples"):
        _study(study__samples=3)  # no random parameter to draw


def test_the_shipped_example_study_is_valid():
    from pathlib import Path

    from springmesh.sweep import load

    st = load(Path(__file__).parents[1] / "examples" / "bed_stiffness.toml")
    assert st.n_cases() == 15 and st.varied_keys == ("material.k", "load.mass")


def test_the_summary_labels_carry_units():
    from springmesh.sweep.results import _series_name, label

    assert label("material.k") == "material.k [N/m]" and label("load.mass") == "load.mass [kg]"
    assert label("d_mean") == "d_mean [m]" and label("k_eq") == "k_eq [N/m]"
    assert label("oracle_rel_err") == "oracle_rel_err"  # dimensionless
    assert label("material.joint") == "material.joint"
    assert _series_name({"load.mass": 5.0, "engine.name": "msd"}) == (
        "load.mass = 5 kg, engine.name = msd"
    )


@pytest.mark.skipif(sys.platform != "linux", reason="the reaper reads /proc")
def test_a_killed_drivers_ray_helpers_do_not_outlive_it():
    # A new user's first hour: after kill -9 of the driver, two Ray agents (~170 MB) lived
    # a minute more (Ray's own 60 s timeout, telling a dead GCS that the raylet died).
    import signal
    import subprocess
    import time

    from springmesh.cases.reaper import _stat

    code = (
        "import os, sys, time; from springmesh.cases import backends, reaper; "
        "backends.ray_init(1, None); time.sleep(3); "
        "print(' '.join(map(str, reaper.descendants(os.getpid()))), flush=True); "
        "os.kill(os.getpid(), 9)"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=180)  # fmt: skip
    assert run.returncode == -signal.SIGKILL, run.stderr[-2000:]
    pids = [int(p) for p in run.stdout.split()]
    assert len(pids) >= 3, run.stdout  # gcs, raylet, the agents ...
    deadline = time.monotonic() + 20
    while any(_stat(p) is not None for p in pids) and time.monotonic() < deadline:
        time.sleep(0.5)
    alive = [p for p in pids if _stat(p) is not None]
    assert not alive, f"still running 20 s after the driver was killed: {alive}"
