"""`springmesh reproduce`: the paper's section 4 experiments, tables and plots."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from springmesh.io import atomic_write_text
from springmesh.reproduce.protocol import Case, paper_cases, quick_cases, run_cases, write_csv

# Experiment name (its JSON file and report section) -> function in reproduce.experiments.
EXPERIMENTS = {
    "fig4": "fig4_sheet",
    "fig3_penetration": "fig3_penetration",
    "fig3_shear": "fig3_shear",
}


def precision_cases() -> list[Case]:
    """Section 5: the same case at spacing 1, 0.1 and 0.01 (geometry and load scaled)."""
    return [Case(j, 10, 10.0, 4.0, scale=s) for j in ("sj-axial", "sj-unity") for s in (0.1, 0.01)]


def run_experiment(name: str, out: Path) -> dict[str, Any]:
    """Run one experiment unless its result is stored; store it atomically."""
    from springmesh.reproduce import experiments

    path = out / "experiments" / f"{name}.json"
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        pass
    result = getattr(experiments, EXPERIMENTS[name])()
    atomic_write_text(path, json.dumps(result))
    return result


def reproduce(
    out: str | os.PathLike = "results",
    full: bool = False,
    workers: int = 2,
    progress: bool = True,
    experiments: tuple[str, ...] = tuple(EXPERIMENTS),
    cases: list[Case] | None = None,
) -> Path:
    """Run the protocol (quick selection or every case), the experiments, and the report."""
    from springmesh.reproduce import report

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if cases is None:
        cases = (paper_cases() if full else quick_cases()) + precision_cases()
        # Every case the precision table compares against at scale 1.
        cases += [Case(j, 10, 10.0, 4.0) for j in ("sj-axial", "sj-unity")]
        cases = sorted(set(cases))
    rows = run_cases(cases, out, workers=workers, progress=progress)
    write_csv(rows, out / "cases.csv")
    exps = {name: run_experiment(name, out) for name in experiments}
    return report.write(rows, exps, out)


__all__ = ["Case", "paper_cases", "precision_cases", "quick_cases", "reproduce", "run_cases"]
