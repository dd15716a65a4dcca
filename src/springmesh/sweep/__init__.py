"""Parameter studies: `springmesh sweep study.toml --out DIR`, on Ray or a local pool.

- ``study``: the TOML file, checked whole and expanded into cases (each with a hash of its
  inputs);
- ``case``: one case run and measured (what a worker executes);
- ``backends``: Ray or a local process pool, with a cap on tasks in flight;
- ``results``: the records, the Parquet and CSV tables, the summary and its plots.

Each finished case is written atomically to ``DIR/cases/<hash>.json`` by the driver as it
arrives; a rerun (after a crash, a killed driver, a lost worker) runs only the cases that have
no record with the same inputs.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from springmesh.io import atomic_write_text
from springmesh.sweep import backends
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
    _prepare(out)
    cases = study.cases()
    rows: dict[int, dict[str, Any]] = {}
    for c in cases:
        rec = load_record(out, c)
        if rec is not None:
            rows[c.index] = rec
    reused = len(rows)
    todo = [c for c in cases if c.index not in rows]
    if study.source:  # a study made in Python from tables has no file to keep
        atomic_write_text(out / "study.toml", study.source)
    atomic_write_text(out / "study.json", json.dumps(_study_facts(study), indent=1))

    bar = _bar(len(cases), reused, progress)
    failed = [0]
    t0 = time.perf_counter()

    def done(i: int, row: dict[str, Any]) -> None:
        c = todo[i]
        rows[c.index] = case_row(c, row)
        if rows[c.index]["status"] != "lost":  # a lost worker's case is rerun next time
            atomic_write_text(
                out / "cases" / f"{c.id}.json", json.dumps({"inputs": c.inputs, "row": row})
            )
        if rows[c.index]["status"] not in ("settled", "unsettled"):
            failed[0] += 1
        if bar is not None:
            bar.set_postfix(failed=failed[0], refresh=False)
            bar.update()

    def error(i: int, reason: str) -> None:
        status = "lost" if reason.startswith("worker lost") else "failed"
        done(i, {"status": status, "reason": reason})

    try:
        backends.run_tasks(
            task or case_mod.run,
            [c.inputs for c in todo],
            done,
            error,
            backend=backend,
            workers=workers,
            address=address,
        )
    finally:
        if bar is not None:
            bar.close()
        # Whatever finished is in the tables too, even when the run was interrupted.
        files = write_tables(out, [rows[c.index] for c in cases if c.index in rows], study)
    counts: dict[str, int] = {}
    for r in rows.values():
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    return {
        "study": study.name,
        "cases": len(cases),
        "reused": reused,
        "run": len(todo),
        "wall_time": time.perf_counter() - t0,
        "status": counts,
        "files": files,
    }


def _prepare(out: Path) -> None:
    from springmesh.errors import ParameterError

    if out.exists() and not out.is_dir():
        raise ParameterError("out", str(out), "is a file: give a folder")
    try:
        (out / "cases").mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ParameterError("out", str(out), f"cannot be made: {e.strerror}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise ParameterError("out", str(out), "cannot be written")
    # A driver killed between a temporary file and its rename leaves the temporary file:
    # never a record, so it is only litter.
    for tmp in (out / "cases").glob(".*.tmp"):
        tmp.unlink(missing_ok=True)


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
