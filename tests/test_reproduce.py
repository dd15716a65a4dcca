"""`springmesh reproduce` on a tiny selection: CSV, tables, plots, resume, bad options."""

import csv
import json

import pytest

from springmesh.cli import main
from springmesh.errors import ParameterError
from springmesh.reproduce import experiments, protocol, reproduce
from springmesh.reproduce.protocol import Case

TINY = [
    Case("sj-axial", 5, 10.0, 4.0),
    Case("sj-axial", 5, 1.0, 4.0),
    Case("sj-unity", 5, 10.0, 4.0),
    Case("cj", 5, 10.0, 4.0),
    Case("cj", 10, 10.0, 4.0),
    Case("cj", 10, 1.0, 4.0),
    Case("sj-axial", 5, 1.0, 4.0, scale=0.1),
]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    small = {
        "fig4": experiments.fig4_sheet(duration=0.5, cells=4, size=2.0),
        "fig3_penetration": experiments.fig3_penetration(cells=4),
        "fig3_shear": experiments.fig3_shear(cells=4),
    }
    (out / "experiments").mkdir()
    for name, result in small.items():  # stored results are reused, not recomputed
        (out / "experiments" / f"{name}.json").write_text(json.dumps(result))
    report = reproduce(out, cases=TINY, workers=2, progress=False)
    return out, report


def test_csv_has_every_case_and_the_required_columns(tiny_run):
    out, _ = tiny_run
    with open(out / "cases.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(TINY)
    for col in ("joint", "cells", "cube_mass", "cube_edge", "d_mean", "k_eq", "settled",
                "wall_time"):  # fmt: skip
        assert col in rows[0]
    settled = [r for r in rows if r["settled"] == "True"]
    assert settled, "no case settled"
    for r in settled:
        assert float(r["k_eq"]) == pytest.approx(
            float(r["cube_mass"]) * float(r["scale"]) * 9.81 / float(r["d_mean"]), rel=1e-6
        )
    for r in rows:
        if r["joint"] != "cj":
            assert float(r["oracle_d_mean"]) > 0
        if r["settled"] != "True":
            assert r["d_mean"] == "" and r["reason"]  # no number reported as if it had


def test_report_has_the_tables_and_plots(tiny_run):
    out, report = tiny_run
    text = report.read_text()
    for heading in ("Table 1", "Table 2", "Table 3", "Table 4", "Table 5", "Fig. 4", "Fig. 3",
                    "D_mean = a·F^b", "Section 5", "What differs"):  # fmt: skip
        assert heading in text
    assert "181" in text and "63" in text  # Table 1
    # Paper values sit beside ours: 5x5 CJ cube-4 is 1.087 in the paper's Table 4.
    assert "/ 1.087 (" in text
    for png in ("d_mean_vs_resolution.png", "k_eq_vs_resolution.png", "k_eq_vs_load.png",
                "deflection_profile.png", "fig4_tip_sag.png"):  # fmt: skip
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_rerun_skips_finished_cases_and_resumes_after_interruption(tiny_run, monkeypatch):
    out, _ = tiny_run
    calls = []
    real = protocol.run_case

    def counting(case, max_time=60.0):
        calls.append(case.id)
        return real(case, max_time)

    monkeypatch.setattr(protocol, "run_case", counting)
    protocol.run_cases(TINY, out, workers=1, progress=False)
    assert calls == []  # everything was there
    # An interrupted run: one case file missing, one left half-written by a kill.
    (out / "cases" / f"{TINY[0].id}.json").unlink()
    (out / "cases" / f"{TINY[1].id}.json").write_text('{"joint": "sj-ax')
    protocol.run_cases(TINY, out, workers=1, progress=False)
    assert sorted(calls) == sorted([TINY[0].id, TINY[1].id])
    assert not list((out / "cases").glob("*.tmp"))


def test_changed_inputs_are_not_reused(tmp_path):
    case = Case("cj", 5, 1.0, 4.0)
    row = protocol.run_case(case)
    stale = dict(row, protocol_version=0)
    (tmp_path / "cases").mkdir()
    (tmp_path / "cases" / f"{case.id}.json").write_text(json.dumps(stale))
    assert protocol.load_done(case, tmp_path) is None


def test_full_selection_is_every_paper_case():
    cases = protocol.paper_cases()
    assert len(cases) == 3 * 5 * 3 * 4
    assert len({c.id for c in cases}) == len(cases)
    assert {c.cells for c in cases} == {5, 10, 20, 40, 50}


@pytest.mark.parametrize(
    "args, needle",
    [
        (["reproduce", "--workers", "0"], "workers"),
        (["reproduce", "--bogus"], "bogus"),
        (["reproduce", "--workers", "two"], "workers"),
    ],
)
def test_bad_options_one_line_exit_2(capsys, args, needle):
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]


def test_bad_case_is_rejected():
    with pytest.raises(ParameterError, match="joint"):
        Case("hinge", 5, 1.0, 1.0)
