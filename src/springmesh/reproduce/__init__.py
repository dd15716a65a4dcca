"""`springmesh reproduce`: the paper's section 4 experiments, tables and plots."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from springmesh import cases, engines
from springmesh.engines import DEFAULT_ENGINE, make_options
from springmesh.reproduce.protocol import (
    Case,
    other_engine_records,
    paper_cases,
    quick_cases,
    run_cases,
    run_tag,
    write_csv,
)

# Experiment name (its JSON file and report section) -> function in reproduce.experiments.
EXPERIMENTS = {
    "fig4": "fig4_sheet",
    "fig3_penetration": "fig3_penetration",
    "fig3_shear": "fig3_shear",
}


def precision_cases(engine: str = DEFAULT_ENGINE, options: Any = ()) -> list[Case]:
    """Section 5: the same case at spacing 1, 0.1 and 0.01 (geometry and load scaled)."""
    return [
        Case(j, 10, 10.0, 4.0, scale=s, engine=engine, options=options)
        for j in ("sj-axial", "sj-unity")
        for s in (0.1, 0.01)
    ]


def experiment_inputs(name: str, engine: str, options: Mapping[str, Any]) -> dict[str, Any]:
    """The arguments of experiment ``name`` for one engine (Fig. 4 runs every variant an
    engine offers for comparison, e.g. PhysX's two profiles)."""
    opts = make_options(engine, options).to_dict()
    if name == "fig4":
        variants = engines.variants(engine) or (opts,)
        return {"runs": [[engine, make_options(engine, v).to_dict()] for v in variants]}
    return {"engine": engine, "options": opts}


def experiment_case(name: str, engine: str, options: Mapping[str, Any]) -> cases.Case:
    """The stored case of one experiment: ``experiments/NAME_ENGINE-OPTIONS.json``."""
    tag = run_tag(engine, make_options(engine, options).to_dict())
    inputs = experiment_inputs(name, engine, options)
    return cases.Case("experiment", inputs, EXPERIMENT_VERSION, name=f"{name}_{tag}")


def run_experiment(name: str, out: Path, engine: str, options: Mapping[str, Any]) -> dict:
    """Run one experiment unless its result is stored with the same inputs (``cases.Store``
    in ``out/experiments``, written atomically)."""
    from springmesh.reproduce import experiments

    case = experiment_case(name, engine, options)
    store = cases.Store(out, "experiments").prepare()
    result = store.get(case)
    if result is None:
        result = getattr(experiments, EXPERIMENTS[name])(**case.inputs)
        store.put(case, result)
    return result


EXPERIMENT_VERSION = 1


# The main job's engine variants: the paper's construction; PhysX holding the SJ bed, as D6
# drives under its accurate profile (under the original's profile the D6 bed still lost 5 of
# 16 loads: docs/engine.md); and springmesh's exact solver. The three took 81 s on the quick
# cases with 2 workers; MuJoCo alone took 5 min 39 s there, past "a few minutes", so it is
# asked for by name (--engine mujoco).
DEFAULT_VARIANTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("physx", {}),
    ("physx", {"profile": "accurate", "spring_joint": "d6"}),
    ("msd", {}),
)


def protocol_cases(engine: str, opts: tuple, full: bool) -> list[Case]:
    """The protocol's cases on one engine variant: the quick selection or every case, the
    precision cases, and every case the precision table compares against at scale 1."""
    cases = paper_cases(engine=engine, options=opts) if full else quick_cases(engine, opts)
    cases += precision_cases(engine, opts)
    cases += [Case(j, 10, 10.0, 4.0, engine=engine, options=opts) for j in ("sj-axial", "sj-unity")]
    return sorted(set(cases))


def reproduce(
    out: str | os.PathLike = "results",
    full: bool = False,
    workers: int = 2,
    progress: bool = True,
    experiments: tuple[str, ...] = tuple(EXPERIMENTS),
    cases: list[Case] | None = None,
    engine: str = DEFAULT_ENGINE,
    options: Mapping[str, Any] | None = None,
    backend: str = "local",
    address: str | None = None,
    variants: Sequence[tuple[str, Mapping[str, Any]]] | None = None,
) -> Path:
    """Run the protocol (quick selection or every case) on ``engine`` with its ``options``,
    or on each of several engine ``variants`` ((engine, options) pairs) in one run, the
    experiments, and one report: the first variant's tables, with every variant side by
    side. ``backend``: "local" (processes) or "ray" (a local Ray, or the cluster at
    ``address``)."""
    import time

    from springmesh.reproduce import report

    t0 = time.perf_counter()
    runs: list[tuple[str, tuple]] = []
    for e, o in variants or [(engine, options)]:
        run = (e, tuple(make_options(e, o).to_dict().items()))
        if run not in runs:
            runs.append(run)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if cases is None:
        cases = sorted({c for e, opts in runs for c in protocol_cases(e, opts, full)})
    rows = run_cases(
        cases, out, workers=workers, progress=progress, backend=backend, address=address
    )
    write_csv(rows, out / "cases.csv")
    per_run = []
    for e, opts in runs:
        mine = [r for r in rows if r.get("engine") == e and r.get("engine_options") == dict(opts)]
        exps = {name: run_experiment(name, out, e, dict(opts)) for name in experiments}
        per_run.append((e, dict(opts), mine, exps))
    e, opts, primary, exps = per_run[0]
    if not primary:  # cases given for another engine than the first variant's
        primary = rows
    return report.write(
        primary, exps, out, other_engine_records(out, primary),
        variants=per_run if len(per_run) > 1 else (), wall_time=time.perf_counter() - t0,
    )  # fmt: skip


__all__ = [
    "DEFAULT_VARIANTS",
    "Case",
    "paper_cases",
    "precision_cases",
    "quick_cases",
    "reproduce",
    "run_cases",
]
