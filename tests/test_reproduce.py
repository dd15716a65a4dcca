"""`springmesh reproduce` on a tiny selection: CSV, tables, plots, resume, engine runs,
bad options."""

import csv
import json
import shutil

import pytest

from springmesh import cases
from springmesh.cli import main
from springmesh.engines import describe
from springmesh.errors import ParameterError
from springmesh.reproduce import experiment_case, experiments, protocol, report, reproduce, tables
from springmesh.reproduce.protocol import Case

TINY = [
    Case("sj-axial", 5, 10.0, 4.0),
    Case("sj-axial", 5, 1.0, 4.0),
    Case("sj-unity", 5, 10.0, 4.0),
    Case("cj", 5, 10.0, 4.0),
    Case("cj", 5, 1.0, 4.0),
    Case("cj", 10, 10.0, 4.0),
    Case("cj", 10, 1.0, 4.0),
    Case("sj-axial", 5, 1.0, 4.0, scale=0.1),
]
UNITY = {"profile": "unity"}
ACCURATE = {"profile": "accurate"}


def _store_experiments(out, options, small):
    """Small experiments stored as a run of ``options`` would store them, so that
    reproduce reuses them instead of running the full-size ones."""
    store = cases.Store(out, "experiments").prepare()
    for name, result in small.items():
        store.put(experiment_case(name, "physx", options), result)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    fig4 = experiments.fig4_sheet(
        duration=0.5, cells=4, size=2.0, runs=[("physx", UNITY), ("physx", ACCURATE)]
    )
    small = {
        "fig4": fig4,
        "fig3_penetration": experiments.fig3_penetration(cells=4, options=UNITY),
        "fig3_shear": experiments.fig3_shear(cells=4, options=UNITY),
    }
    _store_experiments(out, UNITY, small)
    report_path = reproduce(out, cases=TINY, workers=2, progress=False)
    return out, report_path, fig4


def _section(text, heading):
    """The lines of the section whose heading starts with ``heading``."""
    start = text.index("\n## " + heading)
    end = text.find("\n## ", start + 1)
    return text[start : end if end >= 0 else None].splitlines()


def _table_rows(lines):
    """Markdown table rows as lists of stripped cells, by their first cell."""
    rows = [[c.strip() for c in ln.strip().strip("|").split("|")] for ln in lines]
    return {r[0]: r[1:] for r in rows if len(r) > 1 and not r[0].startswith("---")}


def count_runs(monkeypatch) -> list[str]:
    """The ids of the cases run from now on (protocol.run_case wrapped)."""
    calls: list[str] = []
    real = protocol.run_case

    def counting(case, max_time=60.0, oracle_result=None):
        calls.append(case.id)
        return real(case, max_time, oracle_result)

    monkeypatch.setattr(protocol, "run_case", counting)
    return calls


def test_csv_has_every_case_and_the_required_columns(tiny_run):
    out, _, _ = tiny_run
    with open(out / "cases.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(TINY)
    for col in ("joint", "cells", "cube_mass", "cube_edge", "d_mean", "k_eq", "settled",
                "wall_time", "engine", "engine_options"):  # fmt: skip
        assert col in rows[0]
    assert {(r["engine"], r["engine_options"]) for r in rows} == {
        ("physx", "profile=unity spring_joint=distance")
    }
    assert all(r["id"].endswith("_physx-unity-distance") for r in rows)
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
    out, report_path, _ = tiny_run
    text = report_path.read_text()
    for heading in ("Table 1", "Table 2", "Table 3", "Table 4", "Table 5", "Fig. 4", "Fig. 3",
                    "D_mean = a·F^b", "Section 5", "What differs"):  # fmt: skip
        assert heading in text
    # Paper values sit beside ours: 5x5 CJ cube-4 is 1.087 in the paper's Table 4.
    assert "/ 1.087 (" in text
    # The stored small experiments were reused, not recomputed at full size.
    assert "4x4 cells on 2 m" in text
    for png in ("d_mean_vs_resolution.png", "k_eq_vs_resolution.png", "k_eq_vs_load.png",
                "deflection_profile.png", "fig4_tip_sag.png"):  # fmt: skip
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_table1_rows_are_the_papers(tiny_run):
    _, report_path, _ = tiny_run
    rows = _table_rows(_section(report_path.read_text(), "Table 1"))
    # nodes, links, max connectivity (paper: grid 56 / 181 / 8, beehive 28 / 63 / 6)
    assert rows["grid 6x7"][:3] == ["56", "181", "8"]
    (beehive,) = [v for k, v in rows.items() if k.startswith("beehive 6x7")]
    assert beehive[:3] == ["28", "63", "6"]


def test_report_names_the_engine_run(tiny_run):
    _, report_path, fig4 = tiny_run
    text = report_path.read_text()
    version = describe("physx")["version"]
    assert f"Engine: physx (profile=unity, spring_joint=distance), sapien {version}" in text
    assert "Solver: PGS, 6/1 iterations" in text
    assert "median physx (profile=unity, spring_joint=distance) error against the oracle" in text
    assert "| b (physx (profile=unity, spring_joint=distance)) | b (oracle) |" in text
    assert "D_mean physx (profile=unity, spring_joint=distance) [m]" in text  # Section 5
    assert "Configurable Joints; physx (profile=unity, spring_joint=distance)." in text  # Fig. 3
    assert "PhysX error" not in text and "b (PhysX)" not in text
    # Fig. 4: one row per engine run, named by its label, with its final sags.
    f4 = _table_rows(_section(text, "Fig. 4"))
    for run in fig4["runs"]:
        assert f4[run["label"]] == [
            f"{run['spring']['final']:.2f}",
            f"{run['configurable']['final']:.2f}",
        ]
    assert {run["label"] for run in fig4["runs"]} == {
        "physx (profile=unity, spring_joint=distance)",
        "physx (profile=accurate, spring_joint=distance)",
    }


def test_other_engine_options_are_a_separate_run(tiny_run, tmp_path, monkeypatch):
    src, _, fig4 = tiny_run
    out = tmp_path / "results"
    shutil.copytree(src, out)  # the unity records are there
    _store_experiments(out, ACCURATE, {"fig4": fig4})  # Fig. 4 runs both profiles
    opts = tuple(ACCURATE.items())
    acc = [Case("cj", 5, 1.0, 4.0, options=opts), Case("cj", 5, 10.0, 4.0, options=opts)]
    uni = [Case(a.joint, a.cells, a.cube_mass, a.cube_edge, a.scale) for a in acc]
    assert all(u in TINY for u in uni)  # the same cases with the default (unity) options
    for a, u in zip(acc, uni, strict=True):
        assert a.id != u.id and a.id.endswith("_physx-accurate-distance")
        assert a.inputs() != u.inputs() and a.inputs()["engine_options"] == {
            **ACCURATE,
            "spring_joint": "distance",
        }
    # A unity record where the accurate case's record would be is not taken for it.
    shutil.copy(out / "cases" / f"{uni[0].id}.json", out / "cases" / f"{acc[0].id}.json")
    assert protocol.load_done(acc[0], out) is None

    calls = count_runs(monkeypatch)
    path = reproduce(
        out, cases=acc, workers=1, progress=False, experiments=("fig4",), options=ACCURATE
    )
    assert sorted(calls) == sorted(a.id for a in acc)  # nothing of the unity run reused
    for u in uni:  # and the unity records are left as they were
        assert (out / "cases" / f"{u.id}.json").read_bytes() == (
            src / "cases" / f"{u.id}.json"
        ).read_bytes()

    with open(out / "cases.csv") as f:
        rows = list(csv.DictReader(f))
    assert sorted(r["id"] for r in rows) == sorted(a.id for a in acc)
    assert {(r["engine"], r["engine_options"]) for r in rows} == {
        ("physx", "profile=accurate spring_joint=distance")
    }
    text = path.read_text()
    assert "Engine: physx (profile=accurate, spring_joint=distance), sapien" in text
    assert "Solver: TGS, 32/4 iterations" in text
    assert "median physx (profile=accurate, spring_joint=distance) error against the oracle" in text
    assert "| b (physx (profile=accurate, spring_joint=distance)) | b (oracle) |" in text
    before, _, rest = text.split("## Fig. 4")[0].partition("## Engines side by side")
    side, _, after = rest.partition("\n## ")
    assert (
        "physx (profile=unity, spring_joint=distance)" not in before + after
    )  # the tables are the accurate run's
    assert (
        "physx (profile=unity, spring_joint=distance)" in side
    )  # the unity records are set beside it, there only


def test_report_refuses_rows_of_several_engine_runs(tmp_path):
    rows = [
        {"engine": "physx", "engine_options": UNITY},
        {"engine": "physx", "engine_options": ACCURATE},
    ]
    with pytest.raises(ParameterError, match="exactly one engine") as e:
        report.write(rows, {}, tmp_path)
    assert "physx (profile=accurate); physx (profile=unity)" in str(e.value)
    assert not (tmp_path / "reproduction.md").exists()
    assert tables.engine_of(rows[:1]) == ("physx", UNITY)
    with pytest.raises(ParameterError, match="exactly one engine"):
        tables.engine_of([])


def test_rerun_skips_finished_cases_and_resumes_after_interruption(tiny_run, monkeypatch):
    out, _, _ = tiny_run
    calls = count_runs(monkeypatch)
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
    store = cases.Store(tmp_path).prepare()
    store.put(case.stored(), row)
    assert protocol.load_done(case, tmp_path) == row
    # the same record under an older protocol, or with other inputs: not reused
    old = cases.Case("reproduce", case.inputs(), protocol.PROTOCOL_VERSION - 1, name=case.id)
    store.put(old, row)
    assert protocol.load_done(case, tmp_path) is None
    other = cases.Case("reproduce", {**case.inputs(), "cells": 6}, protocol.PROTOCOL_VERSION,
                       name=case.id)  # fmt: skip
    store.put(other, row)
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


def test_the_report_sets_other_engines_side_by_side():
    from springmesh.reproduce import tables

    def row(engine, d_mean, settled=True, reason="settled"):
        return {
            "joint": "sj-unity", "cells": 5, "cube_mass": 10.0, "cube_edge": 4.0, "scale": 1.0,
            "engine": engine, "engine_options": {}, "d_mean": d_mean if settled else None,
            "oracle_d_mean": 0.30, "oracle_rel_err": d_mean / 0.30 - 1 if settled else None,
            "settled": settled, "reason": reason,
        }  # fmt: skip

    assert tables.side_by_side([row("msd", 0.30)], []) == ""
    text = tables.side_by_side([row("msd", 0.30)], [row("physx", 0.10)])
    assert "msd and physx" in text and "+0.0 % / -66.7 % (1)" in text
    assert "| 0.300 | 0.100 | 0.300 |" in text  # the case where they part, with the oracle
    lost = row("physx", 0.0, settled=False, reason="the load fell through the mesh at t=2.40 s")
    text = tables.side_by_side([row("msd", 0.30)], [lost])
    assert "| 1 / 0 | 0 / 1 |" in text and "physx: the load fell through" in text


def test_an_experiment_that_blows_up_is_reported_and_the_others_go_on(monkeypatch):
    # An engine that cannot hold a run (a blow-up) leaves its row in the report, named,
    # instead of ending the whole reproduction with an error.
    from springmesh import experiment as ex
    from springmesh.errors import SimulationError

    calls = []

    def blow_up(scene, engine, options, criterion):
        calls.append(scene.material.colliders)
        raise SimulationError("the simulation blew up at t=0.150 s")

    monkeypatch.setattr(ex, "run_scene", blow_up)
    p = experiments.fig3_penetration(cells=2, layers=2)
    assert calls == ["all", "top"]
    assert p["all"]["penetration"] is None and "blew up" in p["all"]["reason"]
    md = tables.fig3_penetration(p)
    assert "| every layer | – | the simulation blew up" in md
    f4 = {"cells": 2, "size": 1.0, "k": 1.0, "c": 1.0, "runs": [
        {"label": "x", "engine": "x", "spring": {"final": float("nan")},
         "configurable": {"final": 0.25}}]}  # fmt: skip
    assert "| x | blew up | 0.25 |" in tables.fig4(f4)


def test_an_engines_report_note_is_said_where_it_ran():
    def f4(*engines):
        runs = [{"label": e, "engine": e, "spring": {"final": 0.1},
                 "configurable": {"final": 0.2}} for e in engines]  # fmt: skip
        return tables.fig4({"cells": 2, "size": 1.0, "k": 1.0, "c": 1.0, "runs": runs})

    note = "Under PGS with 6 iterations"
    assert note in f4("physx", "msd") and f4("physx", "physx").count(note) == 1
    assert note not in f4("msd", "mujoco")


def test_several_engine_variants_make_one_report_with_a_column_each(tmp_path):
    from springmesh.engines import make_options

    variants = [("physx", {"spring_joint": "d6"}), ("msd", {})]
    full = [(e, tuple(make_options(e, o).to_dict().items())) for e, o in variants]
    cases = [Case("sj-unity", 5, 10.0, edge, engine=e, options=o)
             for e, o in full for edge in (2.0, 4.0)]  # fmt: skip
    path = reproduce(tmp_path, cases=cases, workers=2, progress=False, experiments=(),
                     variants=variants)  # fmt: skip
    text = path.read_text()
    overview = _table_rows(_section(text, "What each engine shows"))
    assert set(overview) >= {"physx", "msd"}  # one variant of each: the engine names it
    assert overview["msd"][0].startswith("2/2, 0 lost")  # msd holds both SJ-bed loads
    table = _section(text, "Table 2 across engines")
    assert "| cells | cube | paper | oracle | physx | msd |" in table
    row = next(ln for ln in table if ln.startswith("| 5x5 | 4 m |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2] == "1.383" and float(cells[3]) > 0  # the paper's, the oracle's
    assert cells[5].endswith("(+0 %)") or cells[5].endswith("(-0 %)")  # msd on the oracle
    assert "## Table 4 across engines: CJ" in text and "## Table 3 across engines" in text
    for plot in ("engines_sj_bed", "engines_d_mean_vs_resolution", "engines_k_eq_vs_load",
                 "engines_deflection_profile"):  # fmt: skip
        assert (tmp_path / f"{plot}.png").stat().st_size > 1000, plot
        assert f"{plot}.png" in text
    with open(tmp_path / "cases.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4 and {r["engine"] for r in rows} == {"physx", "msd"}


def test_engine_variants_are_parsed_and_checked_by_name():
    from springmesh.cli.run import engine_variants
    from springmesh.reproduce import DEFAULT_VARIANTS

    v = engine_variants(["physx:spring_joint=d6,profile=accurate", "msd"], ["rtol=0.001"], ())
    assert [e for e, _ in v] == ["physx", "msd"]
    assert (v[0][1]["spring_joint"], v[0][1]["profile"]) == ("d6", "accurate")
    assert v[1][1]["rtol"] == 0.001 and "rtol" not in v[0][1]  # only where the engine has it
    defaults = engine_variants(None, [], DEFAULT_VARIANTS)
    assert [e for e, _ in defaults] == ["physx", "physx", "msd"]
    with pytest.raises(ParameterError, match="bogus"):
        engine_variants(["msd"], ["bogus=1"], ())
    with pytest.raises(ParameterError, match="engine"):
        engine_variants(["ode"], [], ())
    with pytest.raises(ParameterError, match="spring_joint"):
        engine_variants(["physx:spring_joint=rope"], [], ())


def test_a_scenes_oracle_is_solved_once_for_every_engine_variant(tmp_path, monkeypatch):
    solved = []
    real = protocol.run_oracle

    def counting(inputs):
        solved.append(inputs)
        return real(inputs)

    monkeypatch.setattr(protocol, "run_oracle", counting)
    variants = [Case("cj", 5, 1.0, 4.0), Case("cj", 5, 1.0, 4.0, engine="msd")]
    rows = protocol.run_cases(variants, tmp_path, workers=1, progress=False)
    assert len(solved) == 1 and solved[0]["model"] == "configurable"
    assert rows[0]["oracle_d_mean"] == rows[1]["oracle_d_mean"] > 0
    assert len(list((tmp_path / "oracles").glob("*.json"))) == 1
    protocol.run_cases([Case("cj", 5, 1.0, 4.0, engine="msd", options=(("rtol", 1e-3),))],
                       tmp_path, workers=1, progress=False)  # fmt: skip
    assert len(solved) == 1  # a third variant later: the stored oracle


def test_an_oracle_that_fails_leaves_its_cases_without_one(tmp_path, monkeypatch):
    from springmesh import oracle
    from springmesh.errors import SimulationError

    def fails(*a, **k):
        raise SimulationError("oracle: Newton did not converge in 500 iterations")

    monkeypatch.setattr(oracle, "solve", fails)
    (row,) = protocol.run_cases([Case("cj", 5, 1.0, 4.0)], tmp_path, workers=1, progress=False)
    assert row["settled"] and row["oracle_d_mean"] is None and row["oracle_rel_err"] is None
    (kept,) = [json.loads(p.read_text()) for p in (tmp_path / "oracles").glob("*.json")]
    assert "did not converge" in kept["result"]["failed"]  # kept: it would fail again
