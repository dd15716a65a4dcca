"""Commands that run engines: simulate, reproduce, engines."""

from pathlib import Path
from typing import Annotated, Any

import typer

from springmesh.cli.options import (
    JsonOut,
    KindOrPreset,
    PresetOpt,
    apply_preset,
    build_topology,
    checked_engine_options,
    engine_options,
    material_options,
    parse_assignments,
    topology_options,
)
from springmesh.cli.output import emit
from springmesh.engines import make_options
from springmesh.errors import ParameterError


@topology_options()
@material_options()
@engine_options()
def simulate(
    ctx: typer.Context,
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
        Path | None,
        typer.Option(
            help="Write the final state (.obj, .ply, .json, .npz), or the whole run as "
            "time samples (.usd, .usda, .usdc: the mesh, the cube; docs/usd.md)."
        ),
    ] = None,
    fps: Annotated[float, typer.Option(help="USD runs: frames per second.")] = 30.0,
    kind: KindOrPreset = None,
    preset: PresetOpt = None,
    as_json: JsonOut = False,
) -> None:
    """Run one scenario to rest (cube dropped centred on the mesh) and print its measurements.
    With --preset, a named set-up (its ground and load included) under the flags given."""
    from springmesh import io
    from springmesh.errors import check_positive
    from springmesh.experiment import run_scene
    from springmesh.material import Material
    from springmesh.rest import RestCriterion
    from springmesh.scene import Box, Ground, Scene

    check_positive("cube_mass", cube_mass, allow_zero=True)  # before anything is built
    check_positive("cube_edge", cube_edge)
    from springmesh.io import usd

    check_positive("fps", fps)
    if out is not None:
        io.check_writable(out, (*io.SUFFIXES, *usd.USD_SUFFIXES))
    as_usd = out is not None and out.suffix.lower() in usd.USD_SUFFIXES
    kind, (cube_mass, cube_edge), ground = apply_preset(
        ctx, preset, kind, topology_params, material, (cube_mass, cube_edge)
    )
    top = build_topology(kind, topology_params)
    mat = Material().replace(**material)
    objects = (Box(edge=cube_edge, mass=cube_mass),) if cube_mass > 0 else ()
    floor = None if ground is None else Ground(height=ground)
    scene = Scene(top, mat, objects, ground=floor)
    crit = RestCriterion(speed=rest_speed, hold=hold, max_time=max_time)
    recorder: list[usd.Recorder] = []

    def record(s) -> None:  # the recorder needs the built simulation: made at the first call
        if not recorder:
            recorder.append(usd.Recorder(s, fps))
        recorder[0].offer(s)

    opts = checked_engine_options(engine, engine_opts)
    result, sim = run_scene(scene, engine, opts, crit, on_step=record if as_usd else None)
    data = result.to_dict()
    if as_usd:
        data["out"] = str(recorder[0].write(out))
        data["frames"] = recorder[0].frames
    elif out is not None:
        data["out"] = str(io.export(top, out, positions=sim.state().node_positions))
    emit(data, as_json, "simulation")


def reproduce(
    engine: Annotated[
        list[str] | None,
        typer.Option(
            help="An engine variant (repeat): NAME or NAME:KEY=VALUE[,KEY=VALUE], e.g. "
            "physx:spring_joint=d6. Default: physx, physx:profile=accurate,spring_joint=d6 and "
            "msd, side by side in one report."
        ),
    ] = None,
    engine_option: Annotated[
        list[str] | None,
        typer.Option(help="KEY=VALUE for every variant whose engine has that option (repeat)."),
    ] = None,
    full: Annotated[bool, typer.Option("--full", help="Every case of the paper (180).")] = False,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("results"),
    workers: Annotated[int, typer.Option(help="Cases running at once.")] = 2,
    backend: Annotated[
        str, typer.Option(help="local (spawned processes) or ray (docs/sweeps.md).")
    ] = "local",
    address: Annotated[
        str | None, typer.Option(help="--backend ray: join the cluster at auto or HOST:PORT.")
    ] = None,
    progress: Annotated[bool, typer.Option(help="Show a progress bar on stderr.")] = True,
    as_json: JsonOut = False,
) -> None:
    """Reproduce the paper's section 4: cases, oracle, experiments, tables and plots, on one
    engine variant or several side by side in one report.

    The default is a quick selection (minutes on 2 cores) on physx as the paper built it,
    physx with D6 drives under its accurate profile, and msd; finished cases are kept in OUT
    and skipped on a rerun (a case is reused only with the same engine and options).
    """
    from springmesh.cases.backends import check_backend
    from springmesh.reproduce import DEFAULT_VARIANTS
    from springmesh.reproduce import reproduce as run

    if workers < 1:
        raise ParameterError("workers", workers, "must be >= 1")
    check_backend(backend, workers, address)
    variants = engine_variants(engine, engine_option or [], DEFAULT_VARIANTS)
    report = run(
        out, full=full, workers=workers, progress=progress and not as_json,
        backend=backend, address=address, variants=variants,
    )  # fmt: skip
    files = sorted(str(p) for p in Path(out).iterdir() if p.is_file())
    first, opts = variants[0]
    listed = [{"engine": e, "options": o} for e, o in variants]
    emit({"report": str(report), "engine": first, "options": opts, "variants": listed,
          "files": files}, as_json)  # fmt: skip


def engine_variants(
    given: list[str] | None,
    assignments: list[str],
    default: Any,
) -> list[tuple[str, dict[str, Any]]]:
    """The engine variants of --engine (NAME or NAME:KEY=VALUE,...), each with its full
    checked options; --engine-option goes to every variant that has it, and
    one that no variant has is refused by name."""
    from springmesh.engines import ENGINES
    from springmesh.errors import check_choice

    raw: list[tuple[str, dict[str, Any]]] = []
    for item in given or []:
        name, _, rest = item.partition(":")
        check_choice("engine", name, ENGINES)
        raw.append((name, parse_assignments("--engine", rest.split(",")) if rest else {}))
    if not raw:
        raw = [(e, dict(o)) for e, o in default]
    common = parse_assignments("--engine-option", assignments)
    taken = set()
    variants = []
    for name, opts in raw:
        fields = set(make_options(name).to_dict())
        mine = {k: v for k, v in common.items() if k in fields}
        taken |= set(mine)
        variants.append((name, checked_engine_options(name, {**mine, **opts})))
    for key in common:
        if key not in taken:
            names = ", ".join(sorted({n for n, _ in raw}))
            raise ParameterError(key, common[key], f"is an option of none of the engines {names}")
    return variants


def engines(as_json: JsonOut = False) -> None:
    """The registered engines: package, version, capabilities and options."""
    from springmesh.engines import ENGINES, describe

    rows = [describe(name) for name in ENGINES]
    if as_json:
        emit(rows, True)
        return
    keys = ("engine", "available", "version", "needs", "capabilities", "options")
    for r in rows:
        r["needs"] = f"{r['package']} {r['package_version'] or '(not installed)'}"
    emit([{k: r[k] for k in keys} for r in rows], False, "engines")
    for r in rows:
        typer.echo(f"{r['engine']}: {r['summary']} (Python package {r['package']})")


def bench(
    workload: Annotated[
        str,
        typer.Option(
            help="Workload: paper, fig4, grids, scale, batch or env (docs/benchmarks.md)."
        ),
    ] = "paper",
    engine: Annotated[
        list[str] | None,
        typer.Option(
            help="An engine to time, NAME or NAME:KEY=VALUE,... for a variant (repeat; "
            "default: every engine)."
        ),
    ] = None,
    steps: Annotated[int, typer.Option(help="Steps timed per case.")] = 100,
    cells: Annotated[
        list[int] | None,
        typer.Option(help="grids, scale: cells per side; batch, env: scenes (repeat)."),
    ] = None,
    engine_option: Annotated[
        list[str] | None, typer.Option(help="ENGINE:KEY=VALUE, an engine's option (repeat).")
    ] = None,
    all_cores: Annotated[
        bool, typer.Option(help="Run on every core (default: pinned to one, as compared).")
    ] = False,
    as_json: JsonOut = False,
) -> None:
    """Time the engines on one workload in the same run: steps/s and the ratio to the first
    engine (compare ratios within one run: the machine's speed varies between runs)."""
    from springmesh import bench as b
    from springmesh.cli.options import parse_assignments, parse_engine_assignments

    options = parse_engine_assignments("--engine-option", engine_option or [])
    variants = None
    if engine:
        variants = []
        for item in engine:
            name, _, rest = item.partition(":")
            own = parse_assignments("--engine", rest.split(",")) if rest else {}
            variants.append((name, own))
    # the batch and env workloads set their own cores (1 and 2)
    cpu = None if all_cores or workload in ("batch", "env") else b.one_core()
    rows = b.run(workload, None, steps, cells, options, variants=variants)
    if as_json:
        emit({"workload": workload, "cpu": cpu, "rows": rows}, True)
        return
    keys = list(dict.fromkeys(k for r in rows for k in r))
    emit([{k: r.get(k, "") for k in keys} for r in rows], False, f"bench: {workload}")


def register(app: typer.Typer) -> None:
    for command in (simulate, reproduce, engines, bench):
        app.command()(command)
