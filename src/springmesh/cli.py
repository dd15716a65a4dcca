"""The springmesh command line. User errors print one line on stderr and exit with code 2."""

from __future__ import annotations

import json
import sys
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer

from springmesh import topology as tp
from springmesh.errors import SpringmeshError

app = typer.Typer(
    add_completion=False,
    pretty_exceptions_enable=False,
    help="springmesh: deformable Mass-Spring-Damper materials on native physics engines.",
)


class Kind(StrEnum):
    grid = "grid"
    beehive = "beehive"
    multilayer = "multilayer"


# -- shared options (one definition, used by every command that builds a topology) ----------
KindArg = Annotated[Kind, typer.Argument(help="Topology: grid, beehive or multilayer.")]
Cells = Annotated[
    tuple[int, int] | None, typer.Option(help="Cells per side, x y (nodes per side = cells+1).")
]
Size = Annotated[tuple[float, float] | None, typer.Option(help="Base B and height H [m].")]
Spacing = Annotated[float | None, typer.Option(help="Node spacing S [m] (default 1).")]
Connectivity = Annotated[int, typer.Option(help="Grid connectivity: 4 or 8.")]
Layout = Annotated[str, typer.Option(help="Beehive layout: paper or area.")]
Layers = Annotated[int, typer.Option(help="Multilayer: layer count L.")]
Separation = Annotated[float | None, typer.Option(help="Multilayer: separation D [m].")]
Interlayer = Annotated[
    str | None,
    typer.Option(help="Multilayer: vertical, vertical+4, vertical+8 (grid), vertical+6."),
]
Base = Annotated[str, typer.Option(help="Multilayer: layers are grid or beehive.")]
DiagonalFactor = Annotated[float, typer.Option(help="Stiffness factor of grid diagonals.")]
JsonOut = Annotated[bool, typer.Option("--json", help="Machine-readable JSON on stdout.")]


def build_topology(
    kind: Kind,
    cells: tuple[int, int] | None,
    size: tuple[float, float] | None,
    spacing: float | None,
    connectivity: int = 8,
    layout: str = "paper",
    layers: int = 2,
    separation: float | None = None,
    interlayer: str | None = None,
    base: str = "grid",
    diagonal_factor: float = tp.lattice.SQRT2,
) -> tp.Topology:
    if kind is Kind.grid:
        return tp.grid(cells, size, spacing, connectivity, diagonal_factor)
    if kind is Kind.beehive:
        return tp.beehive(cells, size, spacing, layout)
    return tp.multilayer(
        cells, size, spacing, layers, separation, interlayer, base, connectivity, layout,
        diagonal_factor,
    )  # fmt: skip


def emit(data: dict[str, Any] | list, as_json: bool, title: str = "") -> None:
    """Print ``data`` as JSON or as a readable table."""
    if as_json:
        typer.echo(json.dumps(data, indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    rows = data if isinstance(data, list) else [data]
    table = Table(title=title or None)
    keys = list(rows[0])
    for k in keys:
        table.add_column(k)
    for r in rows:
        table.add_row(*(_fmt(r[k]) for k in keys))
    if isinstance(data, dict):  # one record reads better vertically
        table = Table(title=title or None, show_header=False)
        table.add_column("quantity")
        table.add_column("value")
        for k, v in data.items():
            table.add_row(k, _fmt(v))
    Console().print(table)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, dict):
        return ", ".join(f"{k}={_fmt(x)}" for k, x in v.items())
    return str(v)


@app.command()
def info(
    kind: KindArg,
    cells: Cells = None,
    size: Size = None,
    spacing: Spacing = None,
    connectivity: Connectivity = 8,
    layout: Layout = "paper",
    layers: Layers = 2,
    separation: Separation = None,
    interlayer: Interlayer = None,
    base: Base = "grid",
    diagonal_factor: DiagonalFactor = tp.lattice.SQRT2,
    colliders: Annotated[str, typer.Option(help="Colliders on all layers or top only.")] = "all",
    as_json: JsonOut = False,
) -> None:
    """Resource statistics of a topology: nodes, links by kind, joints, colliders, connectivity."""
    from springmesh.errors import check_choice

    check_choice("colliders", colliders, ("all", "top"))
    top = build_topology(
        kind, cells, size, spacing, connectivity, layout, layers, separation, interlayer, base,
        diagonal_factor,
    )  # fmt: skip
    emit(tp.resource_stats(top, colliders), as_json, f"{kind.value} topology")


@app.command()
def table1(
    cells: Cells = (6, 7),
    spacing: Spacing = 1.0,
    as_json: JsonOut = False,
) -> None:
    """The paper's Table 1 (grid vs beehive) with equal-area and equal-node comparisons."""
    emit(tp.table1(cells or (6, 7), spacing or 1.0), as_json, "Table 1: resources")


@app.command()
def export(
    kind: KindArg,
    out: Annotated[Path, typer.Option(help="Output file: .obj, .ply, .json or .npz.")],
    cells: Cells = None,
    size: Size = None,
    spacing: Spacing = None,
    connectivity: Connectivity = 8,
    layout: Layout = "paper",
    layers: Layers = 2,
    separation: Separation = None,
    interlayer: Interlayer = None,
    base: Base = "grid",
    diagonal_factor: DiagonalFactor = tp.lattice.SQRT2,
    template: Annotated[
        Path | None, typer.Option(help="Start from node positions in a template JSON.")
    ] = None,
    as_json: JsonOut = False,
) -> None:
    """Export a topology as a surface mesh (OBJ, PLY) or a lossless description (JSON, NPZ)."""
    from springmesh import io

    top = build_topology(
        kind, cells, size, spacing, connectivity, layout, layers, separation, interlayer, base,
        diagonal_factor,
    )  # fmt: skip
    if template is not None:
        top = top.with_positions(io.load_template(template))
    path = io.export(top, out)
    emit({"out": str(path), "nodes": top.n_nodes, "triangles": len(top.triangles)}, as_json)


def _parse_assignments(items: list[str]) -> dict[str, Any]:
    """``key=value`` strings to a dict, values parsed as JSON where they can be."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            from springmesh.errors import ParameterError

            raise ParameterError("--material", item, "must be KEY=VALUE")
        try:
            out[key.replace("-", "_")] = json.loads(raw)
        except json.JSONDecodeError:
            out[key.replace("-", "_")] = raw
    return out


@app.command()
def simulate(
    kind: KindArg,
    cells: Cells = None,
    size: Size = None,
    spacing: Spacing = None,
    connectivity: Connectivity = 8,
    layout: Layout = "paper",
    layers: Layers = 2,
    separation: Separation = None,
    interlayer: Interlayer = None,
    base: Base = "grid",
    joint: Annotated[str, typer.Option(help="spring (Spring Joint) or configurable.")] = "spring",
    spring_model: Annotated[
        str, typer.Option(help="Spring Joint semantics: unity (coincident anchors) or axial.")
    ] = "unity",
    k: Annotated[float, typer.Option(help="Link stiffness [N/m].")] = 10.0,
    c: Annotated[float, typer.Option(help="Link damping [N s/m].")] = 1.0,
    diagonal_factor: Annotated[
        float | None, typer.Option(help="k, c factor of diagonals (default sqrt 2).")
    ] = None,
    node_mass: Annotated[float, typer.Option(help="Node mass [kg].")] = 0.01,
    radius: Annotated[
        float | None, typer.Option(help="Node collider radius [m] (default: spacing).")
    ] = None,
    friction: Annotated[float, typer.Option(help="Node friction.")] = 0.6,
    node_gravity: Annotated[bool, typer.Option(help="Gravity on the nodes.")] = False,
    fixed: Annotated[
        str, typer.Option(help="perimeter, none, edge-xmin, edge-xmax, edge-ymin, edge-ymax.")
    ] = "perimeter",
    freeze_rotation: Annotated[bool, typer.Option(help="Lock free nodes' rotation.")] = False,
    colliders: Annotated[str, typer.Option(help="Node colliders on all layers or top.")] = "all",
    material: Annotated[
        list[str] | None, typer.Option(help="Any other material parameter, KEY=VALUE (repeat).")
    ] = None,
    cube_mass: Annotated[float, typer.Option(help="Load cube mass [kg]; 0 for none.")] = 0.0,
    cube_edge: Annotated[float, typer.Option(help="Load cube edge [m].")] = 1.0,
    profile: Annotated[str, typer.Option(help="Engine profile: unity or accurate.")] = "unity",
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
    from springmesh.engines import RestCriterion
    from springmesh.experiment import run_scene
    from springmesh.material import Material
    from springmesh.scene import Box, Scene

    top = build_topology(
        kind, cells, size, spacing, connectivity, layout, layers, separation, interlayer, base,
        tp.lattice.SQRT2 if diagonal_factor is None else diagonal_factor,
    )  # fmt: skip
    params: dict[str, Any] = dict(
        joint=joint, spring_model=spring_model, k=k, c=c, diagonal_factor=diagonal_factor,
        node_mass=node_mass, collider_radius=radius, friction=friction,
        node_gravity=node_gravity, fixed=fixed, freeze_rotation=freeze_rotation,
        colliders=colliders,
    )  # fmt: skip
    params.update(_parse_assignments(material or []))
    mat = Material().replace(**params)
    objects = (Box(edge=cube_edge, mass=cube_mass),) if cube_mass > 0 else ()
    scene = Scene(top, mat, objects)
    crit = RestCriterion(speed=rest_speed, hold=hold, max_time=max_time)
    result, sim = run_scene(scene, criterion=crit, profile=profile)
    data = result.to_dict()
    if out is not None:
        data["out"] = str(io.export(top, out, positions=sim.node_positions()))
    emit(data, as_json, "simulation")


@app.command()
def reproduce(
    full: Annotated[bool, typer.Option("--full", help="Every case of the paper (180).")] = False,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("results"),
    workers: Annotated[int, typer.Option(help="Parallel local processes.")] = 2,
    progress: Annotated[bool, typer.Option(help="Show a progress bar on stderr.")] = True,
    as_json: JsonOut = False,
) -> None:
    """Reproduce the paper's section 4: cases, oracle, experiments, tables and plots.

    The default is a quick selection (minutes on 2 cores); finished cases are kept in OUT and
    skipped on a rerun.
    """
    from springmesh.errors import ParameterError
    from springmesh.reproduce import reproduce as run

    if workers < 1:
        raise ParameterError("workers", workers, "must be >= 1")
    report = run(out, full=full, workers=workers, progress=progress and not as_json)
    files = sorted(str(p) for p in Path(out).iterdir() if p.is_file())
    emit({"report": str(report), "files": files}, as_json, "reproduction")


def _register_extensions() -> None:
    from springmesh.viewer.cli import register

    register(app)


_register_extensions()


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, turning user errors into one line and exit code 2."""
    args = sys.argv[1:] if argv is None else list(argv)
    try:
        rv = app(args=args or ["--help"], standalone_mode=False, prog_name="springmesh")
        return rv if isinstance(rv, int) else 0
    except SpringmeshError as e:
        typer.echo(f"springmesh: error: {e}", err=True)
        return 2
    except typer.Exit as e:
        return e.exit_code
    except typer.Abort:
        typer.echo("springmesh: aborted", err=True)
        return 130
    except typer.TyperException as e:  # usage errors: unknown option, bad value, missing ...
        msg = " ".join(e.format_message().split())
        typer.echo(f"springmesh: error: {msg}", err=True)
        return 2


def entry() -> None:
    sys.exit(main())
