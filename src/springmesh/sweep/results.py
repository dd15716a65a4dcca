"""A study's results: the case records, one table (Parquet and CSV, a row per case), and the
summary: a table of every measurement and plots of each against each varied parameter."""

from __future__ import annotations

import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from springmesh import cases
from springmesh.errors import ParameterError
from springmesh.io import atomic_write_bytes, atomic_write_text
from springmesh.sweep.study import Case, Study

PARQUET = "results.parquet"
CSV = "results.csv"
OK = ("settled",)  # statuses whose measurements the summary trusts


def case_row(case: Case, row: dict[str, Any]) -> dict[str, Any]:
    """A case's table row: its hash and index, every varied parameter (column: its dotted
    key), the engine and its options, then what the worker measured."""
    inputs = case.inputs
    out: dict[str, Any] = {"case": case.id, "index": case.index, "status": row.get("status")}
    out.update(case.varied)
    for m in inputs["measure"]:
        out[m] = row.get(m)
    out["reason"] = row.get("reason")
    out["engine"] = inputs["engine"]["name"]
    out["engine_options"] = json.dumps(inputs["engine"]["options"], sort_keys=True)
    out.update(row)
    return out


def load_record(out: Path, case: Case) -> dict[str, Any] | None:
    """The stored row of ``case``, if its record is there with the same inputs
    (``cases.Store``)."""
    row = cases.Store(out).get(case.stored())
    return case_row(case, row) if isinstance(row, dict) and "status" in row else None


def _columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    return list(dict.fromkeys(k for r in rows for k in r))


def _cell(v: Any) -> Any:
    """A value one column type can hold: lists (``cells = [10, 10]``) and tables as JSON."""
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _column(values: list[Any]) -> list[Any]:
    """One type per column: numbers stay numbers (ints as floats when mixed), anything else
    mixed with them becomes text."""
    kinds = {type(v) for v in values if v is not None}
    if kinds <= {int, float} or len(kinds) <= 1:
        return [float(v) if kinds == {int, float} and v is not None else v for v in values]
    return [None if v is None else str(v) for v in values]


def write_tables(out: Path, rows: Sequence[dict[str, Any]], study: Study) -> list[str]:
    """``results.parquet`` and ``results.csv`` (atomically); the files written."""
    import csv

    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = _columns(rows)
    data = {c: _column([_cell(r.get(c)) for r in rows]) for c in cols}
    table = pa.table(data) if cols else pa.table({"case": pa.array([], pa.string())})
    table = table.replace_schema_metadata({"study": study.name})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    atomic_write_bytes(out / PARQUET, sink.getvalue().to_pybytes())
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(cols)
    for i in range(len(rows)):
        w.writerow(["" if data[c][i] is None else data[c][i] for c in cols])
    atomic_write_text(out / CSV, buf.getvalue())
    return [str(out / PARQUET), str(out / CSV)]


def read_table(out: Path) -> list[dict[str, Any]]:
    import pyarrow.parquet as pq

    path = Path(out) / PARQUET
    if not path.is_file():
        raise ParameterError("summary", str(out), f"has no {PARQUET}: run the study into it first")
    try:
        return pq.read_table(path).to_pylist()
    except Exception as e:  # pyarrow's errors have no common base: a damaged file
        raise ParameterError("summary", str(path), f"cannot be read: {e}") from None


def _facts(out: Path) -> dict[str, Any]:
    try:
        facts = json.loads((Path(out) / "study.json").read_text())
    except (OSError, ValueError):
        raise ParameterError("summary", str(out), "has no study.json: not a sweep folder") from None
    return facts if isinstance(facts, dict) else {}


def collect(out: Path) -> tuple[list[dict[str, Any]], int | None]:
    """The study's rows from its case records (each finished case writes one at once), and
    its number of cases: a driver killed before it wrote the tables (kill -9) leaves the
    records. Without the study's file (a study made in Python), the tables; ``None`` cases."""
    from springmesh.sweep.study import load

    source = out / "study.toml"
    if not source.is_file():
        return read_table(out), None
    cases = load(source).cases()
    rows = [r for c in cases if (r := load_record(out, c)) is not None]
    if not rows and (out / PARQUET).is_file():
        return read_table(out), len(cases)
    return rows, len(cases)


def summary(out: str | Path, plots: bool = True) -> dict[str, Any]:
    """Counts by status, each measurement's range over the settled cases, and (``plots``)
    one PNG per measurement and varied parameter in ``out/plots``. Built from the case
    records there are; ``of`` is the study's number of cases, and ``note`` says when some
    are missing."""
    out = Path(out)
    facts = _facts(out)
    rows, total = collect(out)
    varied = list(facts.get("vary", {}))
    measure = list(facts.get("measure", []))
    status: dict[str, int] = {}
    for r in rows:
        status[r["status"]] = status.get(r["status"], 0) + 1
    stats = []
    for m in measure:
        v = sorted(x for r in rows if r["status"] in OK and isinstance(x := r.get(m), float))
        stats.append({
            "measurement": m,
            "cases": len(v),
            "min": v[0] if v else None,
            "median": v[len(v) // 2] if v else None,
            "max": v[-1] if v else None,
        })  # fmt: skip
    files = _plots(out, rows, varied, measure, facts.get("vary", {})) if plots else []
    total = facts.get("cases", total) if total is None else total
    note = None
    if isinstance(total, int) and len(rows) < total:
        note = (
            f"{len(rows)} of {total} cases have a record (the run was interrupted, or is "
            "still going): run the study into this folder again to finish it"
        )
    return {"study": facts.get("name"), "cases": len(rows), "of": total, "note": note,
            "status": status, "measurements": stats, "varied": varied, "plots": files,
            "rows": rows}  # fmt: skip


# Units of the keys a study varies, beyond the material's fields (material.UNITS).
_KEY_UNITS = {
    "load.mass": "kg", "load.edge": "m", "topology.size": "m", "topology.spacing": "m",
    "topology.separation": "m", "stop.speed": "m/s", "stop.hold": "s", "stop.max_time": "s",
}  # fmt: skip


def unit(key: str) -> str | None:
    """The unit of a varied key (``material.k``) or a measurement (``d_mean``), if it has one."""
    from springmesh.material import UNITS
    from springmesh.sweep.case import MEASUREMENTS

    if key in MEASUREMENTS:
        u = MEASUREMENTS[key][0]
        return None if u == "-" else u
    section, _, field = key.partition(".")
    if section == "material":
        return UNITS.get(field)
    return _KEY_UNITS.get(key)


def label(key: str) -> str:
    u = unit(key)
    return f"{key} [{u}]" if u else key


def _series_name(values: dict[str, Any]) -> str:
    """A series' legend entry: its varied keys' values, numbers with their units."""
    parts = []
    for k, v in values.items():
        if isinstance(v, (int, float)):
            u = unit(k)
            parts.append(f"{k} = {v:g}" + (f" {u}" if u else ""))
        else:
            parts.append(f"{k} = {v}")
    return ", ".join(parts)


def _numeric_first(group: tuple) -> tuple:
    """A series' sort key: by its values, numbers in order (1, 5, 10, not "1", "10", "5")."""
    return tuple((0, v, "") if isinstance(v, (int, float)) else (1, 0, str(v)) for v in group[0])


def _plots(out: Path, rows, varied, measure, kinds) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    (out / "plots").mkdir(exist_ok=True)
    files = []
    for p in varied:
        xs = [r.get(p) for r in rows]
        if not all(isinstance(x, (int, float)) for x in xs if x is not None):
            continue  # text-valued parameters (an engine's name): no axis to plot along
        others = [q for q in varied if q != p]
        for m in measure:
            fig, ax = plt.subplots(figsize=(5.5, 3.8))
            # One series per value of the other varied keys (a load each), each its own
            # colour and legend entry; cases that did not settle as crosses.
            groups: dict[tuple, list[dict[str, Any]]] = {}
            for r in rows:
                if r.get(p) is not None and isinstance(r.get(m), float):
                    groups.setdefault(tuple(r.get(q) for q in others), []).append(r)
            for n, (key, members) in enumerate(sorted(groups.items(), key=_numeric_first)):
                color = f"C{n % 10}"
                name = _series_name(dict(zip(others, key, strict=True))) if others else None
                ok = sorted((r[p], r[m]) for r in members if r["status"] in OK)
                bad = sorted((r[p], r[m]) for r in members if r["status"] not in OK)
                if ok:
                    ax.plot(*zip(*ok, strict=True), marker="o", ls="-", lw=1, color=color,
                            label=name or "settled")  # fmt: skip
                if bad:
                    ax.plot(*zip(*bad, strict=True), marker="x", ls="", color=color,
                            label=f"{name}: not settled" if name else "not settled")  # fmt: skip
            if kinds.get(p) in ("logrange", "loguniform"):
                ax.set_xscale("log")
                # 1, 2, 5 a decade, written plainly; no minor labels to overlap.
                ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
                ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
                ax.xaxis.set_minor_formatter(NullFormatter())
            ax.set_xlabel(label(p))
            ax.set_ylabel(label(m))
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
            name = f"{m}_vs_{p}.png"
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
            plt.close(fig)
            atomic_write_bytes(out / "plots" / name, buf.getvalue())
            files.append(str(out / "plots" / name))
    return files
