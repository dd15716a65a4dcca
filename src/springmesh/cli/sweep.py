"""`springmesh sweep`: parameter studies on Ray (or a local pool), and their summaries."""

from pathlib import Path
from typing import Annotated

import typer

from springmesh.cli.options import JsonOut
from springmesh.cli.output import emit
from springmesh.errors import ParameterError


def sweep(
    study: Annotated[
        Path | None, typer.Argument(help="The study file (TOML, see docs/sweeps.md).")
    ] = None,
    out: Annotated[Path | None, typer.Option(help="Output folder (records, tables).")] = None,
    backend: Annotated[
        str, typer.Option(help="ray (a local Ray, or --address's cluster) or local (processes).")
    ] = "ray",
    address: Annotated[
        str | None, typer.Option(help="Join a Ray cluster: auto or HOST:PORT.")
    ] = None,
    workers: Annotated[
        int | None, typer.Option(help="Most cases running at once (default: every CPU).")
    ] = None,
    summary: Annotated[
        Path | None, typer.Option(help="Summarise the study in this folder instead: table, plots.")
    ] = None,
    progress: Annotated[bool, typer.Option(help="Show a progress bar on stderr.")] = True,
    as_json: JsonOut = False,
) -> None:
    """Run a parameter study: every case of STUDY not already in OUT, then its tables
    (results.parquet, results.csv). A rerun computes only what is missing."""
    from springmesh import sweep as sw
    from springmesh.cases import backends
    from springmesh.sweep.results import summary as summarise

    if summary is not None:
        if study is not None or out is not None:
            raise ParameterError("summary", str(summary), "takes no STUDY or --out")
        s = summarise(summary)
        if as_json:
            emit({k: v for k, v in s.items()}, True)
            return
        _print_summary(s)
        return
    if study is None or out is None:
        raise ParameterError("study", study, "give STUDY and --out DIR (or --summary DIR)")
    backends.check_backend(backend, workers, address)  # before the study is read
    st = sw.load(study)
    result = sw.run_study(
        st, out, backend=backend, workers=workers, address=address,
        progress=progress and not as_json,
    )  # fmt: skip
    emit(result, as_json, f"sweep: {st.name}")


def _print_summary(s: dict) -> None:
    emit(
        {"study": s["study"], "cases": f"{s['cases']} of {s['of']}", "status": s["status"]},
        False,
        "sweep",
    )
    if s["note"]:
        typer.echo(f"note: {s['note']}")
    emit(s["measurements"], False, "measurements over the settled cases")
    rows = s["rows"]
    if rows and len(rows) <= 50:
        keys = ["index", "status", *s["varied"], *(m["measurement"] for m in s["measurements"])]
        emit([{k: r.get(k) for k in keys} for r in rows], False, "cases")
    if s["plots"]:
        typer.echo(f"{len(s['plots'])} plots in {Path(s['plots'][0]).parent}")


def register(app: typer.Typer) -> None:
    app.command()(sweep)
