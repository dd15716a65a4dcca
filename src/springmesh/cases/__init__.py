"""Cases: one type for every computation that is stored and resumed (the reproduction's
cases and experiments, a sweep's cases, the validation suite's cases), one reuse rule, and
one place that runs them.

- :class:`Case`: what runs it (``kind``), its inputs as JSON values with every default
  spelled out (the engine's options included), and the version of the kind's protocol. Its
  ``key`` hashes all three.
- :class:`Store`: a folder of records, ``<folder>/<file>.json``, each ``{"kind", "version",
  "inputs", "key", "result"}``, written atomically. **The reuse rule:** a record is reused
  only if its kind, version and inputs are the case's. A killed run therefore leaves no
  half-written record, and a rerun runs only what has none.
- :func:`run`: the cases without a record, run on a backend (``backends``: local processes
  or Ray), each result stored by the driver as it arrives.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from springmesh.errors import ParameterError
from springmesh.io import atomic_write_text


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


@dataclasses.dataclass(frozen=True)
class Case:
    """One stored computation. ``name``: its record's file name (default: its key)."""

    kind: str  # what runs it: "reproduce", "experiment", "sweep", "validate"
    inputs: Mapping[str, Any]  # JSON values, every default spelled out
    version: int  # of the kind's protocol: a record of another version is not reused
    name: str = ""

    @functools.cached_property
    def key(self) -> str:
        """A hash of the kind, the version and the inputs (made once: drivers ask often)."""
        text = _canonical({"kind": self.kind, "version": self.version, "inputs": self.inputs})
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    @property
    def file(self) -> str:
        return self.name or self.key


class Store:
    """A folder of case records (see the module docstring)."""

    def __init__(self, out: str | os.PathLike, folder: str = "cases") -> None:
        self.path = Path(out) / folder

    def prepare(self) -> Store:
        """Make the folder, and clear what a killed driver left between a temporary file and
        its rename (never a record, only litter)."""
        out = self.path.parent
        if out.exists() and not out.is_dir():
            raise ParameterError("out", str(out), "is a file: give a folder")
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ParameterError("out", str(out), f"cannot be made: {e.strerror}") from None
        if not os.access(out, os.W_OK | os.X_OK):
            raise ParameterError("out", str(out), "cannot be written")
        for tmp in self.path.glob(".*.tmp"):
            tmp.unlink(missing_ok=True)
        return self

    def get(self, case: Case) -> Any | None:
        """The stored result of ``case``, if its record has the same kind, version and inputs
        (the one reuse rule); else None."""
        record = self._read(self.path / f"{case.file}.json")
        if record is None:
            return None
        same = (record.get("kind"), record.get("version"), record.get("inputs"))
        if same != (case.kind, case.version, json.loads(_canonical(case.inputs))):
            return None
        return record.get("result")

    def put(self, case: Case, result: Any) -> None:
        record = {
            "kind": case.kind, "version": case.version, "inputs": case.inputs,
            "key": case.key, "result": result,
        }  # fmt: skip
        atomic_write_text(self.path / f"{case.file}.json", json.dumps(record))

    def records(self, kind: str | None = None) -> Iterator[dict[str, Any]]:
        """Every readable record in the folder (of ``kind``), in file order: what other runs
        left beside this one. A record being written, or damaged, is skipped."""
        for path in sorted(self.path.glob("*.json")):
            record = self._read(path)
            if record is not None and (kind is None or record.get("kind") == kind):
                yield record

    @staticmethod
    def _read(path: Path) -> dict[str, Any] | None:
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            return None
        return record if isinstance(record, dict) and "result" in record else None


def run(
    cases: Sequence[Case],
    task: Callable[[Any], Any],
    store: Store,
    *,
    payload: Callable[[Case], Any] | None = None,
    keep: Callable[[Any], bool] = lambda result: True,
    on_done: Callable[[Case, Any, bool], None] | None = None,
    on_error: Callable[[Case, str], Any] | None = None,
    keep_errors: bool = False,
    backend: str = "local",
    workers: int | None = 2,
    address: str | None = None,
) -> dict[str, Any]:
    """Every case's result, by key: stored ones reused, the others run as ``task(payload(
    case))`` (default payload: the case's inputs) on ``backend``. Each result is stored as it
    arrives unless ``keep(result)`` is False (a lost worker's case runs again next time).
    ``on_done(case, result, reused)`` sees each as it is known; a case whose worker raised
    gets ``on_error(case, reason)``'s result (default: the error is raised), stored only if
    ``keep_errors`` (a sweep keeps a failure as the case's answer; the reproduction tries the
    case again)."""
    from springmesh.cases import backends

    backends.check_backend(backend, workers, address)
    results: dict[str, Any] = {}
    todo = []
    for c in cases:
        stored = store.get(c)
        if stored is None:
            todo.append(c)
            continue
        results[c.key] = stored
        if on_done:
            on_done(c, stored, True)

    def done(i: int, result: Any) -> None:
        c = todo[i]
        if keep(result):
            store.put(c, result)
        results[c.key] = result
        if on_done:
            on_done(c, result, False)

    def error(i: int, reason: str) -> None:
        c = todo[i]
        if on_error is None:
            raise RuntimeError(f"case {c.file}: {reason}")
        result = on_error(c, reason)
        if keep_errors and keep(result):
            store.put(c, result)
        results[c.key] = result
        if on_done:
            on_done(c, result, False)

    items = [c.inputs if payload is None else payload(c) for c in todo]
    backends.run_tasks(task, items, done, error, backend=backend, workers=workers, address=address)
    return results


__all__ = ["Case", "Store", "run"]
