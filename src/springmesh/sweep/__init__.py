"""Parameter studies: `springmesh sweep study.toml --out DIR`, on Ray or a local pool.

- ``study``: the TOML file, checked whole and expanded into cases (each with a hash of its
  inputs);
- ``case``: one case run and measured (what a worker executes);
- ``springmesh.cases.backends``: Ray or a local process pool, with a cap on tasks in flight;
- ``results``: the records, the Parquet and CSV tables, the summary and its plots.

Each finished case is written atomically to ``DIR/cases/<key>.json`` by the driver as it
arrives (``springmesh.cases``: the one case type, store and reuse rule that reproduce and
validate use too); a rerun (after a crash, a killed driver, a lost worker) runs only the
cases that have no record with the same inputs.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from springmesh import cases
from springmesh.cases import backends
from springmesh.io import atomic_write_text
from springmesh.sweep.results import case_row, load_record, write_tables
from springmesh.sweep.study import Case, Study, load, parse

__all__ = ["Case", "Study", "load", "parse", "run_study"]


def run_study(
    study: Study,
    out: str | os.PathLike,
    backend: str = "ray",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    task: Callable[[Any], Any] | None = None,
) -> dict[str, Any]:
    """Run every case of ``study`` without a record in ``out``; write the tables. Returns
    counts (cases, reused, run, by status) and the files written. ``task``: the function a
    worker runs on a case's inputs (default: :func:`springmesh.sweep.case.run`)."""
    from springmesh.sweep import case as case_mod

    backends.check_backend(backend, workers, address)
    out = Path(out)
    store = cases.Store(out).prepare()
    study_cases = study.cases()
    by_key: dict[str, list[Case]] = {}  # two draws of a random study may be one case
    for c in study_cases:
        by_key.setdefault(c.stored().key, []).append(c)
    rows: dict[int, dict[str, Any]] = {}
    reused = 0
    for c in study_cases:
        rec = load_record(out, c)
        if rec is not None:
            rows[c.index] = rec
            reused += 1
    if study.source:  # a study made in Python from tables has no file to keep
        atomic_write_text(out / "study.toml", study.source)
    atomic_write_text(out / "study.json", json.dumps(_study_facts(study), indent=1))

    bar = _bar(len(study_cases), reused, progress)
    failed = [0]
    t0 = time.perf_counter()

    def done(stored: cases.Case, row: dict[str, Any], was_stored: bool) -> None:
        for c in by_key[stored.key]:
            rows[c.index] = case_row(c, row)
            if row.get("status") not in ("settled", "unsettled"):
                failed[0] += 1
            if bar is not None:
                bar.set_postfix(failed=failed[0], refresh=False)
                bar.update()

    def error(stored: cases.Case, reason: str) -> dict[str, Any]:
        return {"status": "lost" if reason.startswith("worker lost") else "failed",
                "reason": reason}  # fmt: skip

    try:
        todo = {c.stored().key: c.stored() for c in study_cases if c.index not in rows}
        cases.run(
            list(todo.values()), task or case_mod.run,
            store, on_done=done, on_error=error, keep_errors=True, backend=backend,
            workers=workers,
            address=address,
            keep=lambda row: row.get("status") != "lost",  # a lost worker's case runs again
        )  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
        # Whatever finished is in the tables too, even when the run was interrupted.
        files = write_tables(out, [rows[c.index] for c in study_cases if c.index in rows], study)
    counts: dict[str, int] = {}
    for r in rows.values():
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    return {
        "study": study.name,
        "cases": len(study_cases),
        "reused": reused,
        "run": len(study_cases) - reused,
        "wall_time": time.perf_counter() - t0,
        "status": counts,
        "files": files,
    }


def _study_facts(study: Study) -> dict[str, Any]:
    return {
        "name": study.name,
        "measure": list(study.measure),
        "vary": {k: s["kind"] for k, s in study.vary.items()},
        "cases": study.n_cases(),
    }


def _bar(total: int, initial: int, progress: bool):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="case", desc="sweep", smoothing=0.1)
