"""Commands that run engines: simulate, reproduce, engines."""

from pathlib import Path
from typing import Annotated, Any

import typer

from springmesh.cli.options import (
    JsonOut,
    KindArg,
    build_topology,
    checked_engine_options,
    engine_options,
    material_options,
    topology_options,
)
from springmesh.cli.output import emit
from springmesh.errors import ParameterError


@topology_options()
@material_options()
@engine_options()
def simulate(
    kind: KindArg,
    topology_params: dict[str, Any],
    material: dict[str, Any],
    engine: str,
    engine_opts: dict[str, Any],
    cube_mass: Annotated[float, typer.Option(help="Load cube mass [kg]; 0 for none.")] = 0.0,
    cube_edge: Annotated[float, typer.Option(help="Load cube edge [m].")] = 1.0,
    max_time: Annotated[float, typer.Option(help="Give up after this simulated time [s].")] = 60.0,
    rest_speed: Annotated[float, typer.Option(help="Settled below this speed [m/s].")] = 1e-3,
    hold: Annotated[float, typer.Option(help="... held for this long [s].")] = 0.5,
    out: Annotated[
        Path | None, typer.Option(help="Write the final state: .obj, .ply, .json or .npz.")
    ] = None,
    as_json: JsonOut = False,
) -> None:
    """Run one scenario to rest (cube dropped centred on the mesh) and print its measurements."""
    from springmesh import io
    from springmesh.errors import check_positive
    from springmesh.experiment import run_scene
    from springmesh.material import Material
    from springmesh.rest import RestCriterion
    from springmesh.scene import Box, Scene

    check_positive("cube_mass", cube_mass, allow_zero=True)  # before anything is built
    check_positive("cube_edge", cube_edge)
    top = build_topology(kind, topology_params)
    mat = Material().replace(**material)
    objects = (Box(edge=cube_edge, mass=cube_mass),) if cube_mass > 0 else ()
    scene = Scene(top, mat, objects)
    crit = RestCriterion(speed=rest_speed, hold=hold, max_time=max_time)
    result, sim = run_scene(scene, engine, checked_engine_options(engine, engine_opts), crit)
    data = result.to_dict()
    if out is not None:
        data["out"] = str(io.export(top, out, positions=sim.state().node_positions))
    emit(data, as_json, "simulation")


@engine_options()
def reproduce(
    engine: str,
    engine_opts: dict[str, Any],
    full: Annotated[bool, typer.Option("--full", help="Every case of the paper (180).")] = False,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("results"),
    workers: Annotated[int, typer.Option(help="Parallel local processes.")] = 2,
    progress: Annotated[bool, typer.Option(help="Show a progress bar on stderr.")] = True,
    as_json: JsonOut = False,
) -> None:
    """Reproduce the paper's section 4: cases, oracle, experiments, tables and plots.

    The default is a quick selection (minutes on 2 cores); finished cases are kept in OUT and
    skipped on a rerun (a case is reused only with the same engine and options).
    """
    from springmesh.reproduce import reproduce as run

    if workers < 1:
        raise ParameterError("workers", workers, "must be >= 1")
    opts = checked_engine_options(engine, engine_opts)
    report = run(
        out, full=full, workers=workers, progress=progress and not as_json, engine=engine,
        options=opts,
    )  # fmt: skip
    files = sorted(str(p) for p in Path(out).iterdir() if p.is_file())
    emit({"report": str(report), "engine": engine, "options": opts, "files": files}, as_json)


def engines(as_json: JsonOut = False) -> None:
    """The registered engines: package, version, capabilities and options."""
    from springmesh.engines import ENGINES, describe

    rows = [describe(name) for name in ENGINES]
    if as_json:
        emit(rows, True)
        return
    keys = ("engine", "available", "version", "capabilities", "options")
    emit([{k: r[k] for k in keys} for r in rows], False, "engines")
    for r in rows:
        typer.echo(f"{r['engine']}: {r['summary']} (Python package {r['package']})")


def register(app: typer.Typer) -> None:
    for command in (simulate, reproduce, engines):
        app.command()(command)
