"""`springmesh reproduce`: the paper's section 4 experiments, tables and plots."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from springmesh.engines import DEFAULT_ENGINE, engine_module, make_options
from springmesh.io import atomic_write_text
from springmesh.reproduce.protocol import (
    Case,
    other_engine_records,
    paper_cases,
    quick_cases,
    run_cases,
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
        variants = getattr(engine_module(engine), "VARIANTS", ()) or (opts,)
        return {"runs": [[engine, make_options(engine, v).to_dict()] for v in variants]}
    return {"engine": engine, "options": opts}


def run_experiment(name: str, out: Path, engine: str, options: Mapping[str, Any]) -> dict:
    """Run one experiment unless its result is stored with the same inputs; store it
    atomically (``out/experiments/NAME_ENGINE.json``)."""
    from springmesh.reproduce import experiments

    inputs = experiment_inputs(name, engine, options)
    tag = "-".join([engine, *map(str, make_options(engine, options).to_dict().values())])
    path = out / "experiments" / f"{name}_{tag}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        stored = json.loads(path.read_text())
        if stored.get("inputs") == inputs:
            return stored["result"]
    except (OSError, json.JSONDecodeError, AttributeError, KeyError):
        pass
    result = getattr(experiments, EXPERIMENTS[name])(**inputs)
    atomic_write_text(path, json.dumps({"inputs": inputs, "result": result}))
    return result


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
) -> Path:
    """Run the protocol (quick selection or every case) on ``engine`` with its ``options``,
    the experiments, and the report. ``backend``: "local" (processes) or "ray" (a local Ray,
    or the cluster at ``address``)."""
    from springmesh.reproduce import report

    opts = tuple(make_options(engine, options).to_dict().items())
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if cases is None:
        cases = paper_cases(engine=engine, options=opts) if full else quick_cases(engine, opts)
        cases += precision_cases(engine, opts)
        # Every case the precision table compares against at scale 1.
        cases += [
            Case(j, 10, 10.0, 4.0, engine=engine, options=opts) for j in ("sj-axial", "sj-unity")
        ]
        cases = sorted(set(cases))
    rows = run_cases(
        cases, out, workers=workers, progress=progress, backend=backend, address=address
    )
    write_csv(rows, out / "cases.csv")
    exps = {name: run_experiment(name, out, engine, dict(opts)) for name in experiments}
    return report.write(rows, exps, out, other_engine_records(out, rows))


__all__ = ["Case", "paper_cases", "precision_cases", "quick_cases", "reproduce", "run_cases"]
