"""Commands on topologies alone: info, table1, export."""

from pathlib import Path
from typing import Annotated, Any

import typer

from springmesh import topology as tp
from springmesh.cli.options import (
    JsonOut,
    KindArg,
    build_topology,
    topology_options,
)
from springmesh.cli.output import emit
from springmesh.errors import check_choice
from springmesh.material import COLLIDERS


@topology_options()
def info(
    kind: KindArg,
    topology_params: dict[str, Any],
    colliders: Annotated[str, typer.Option(help="Colliders on all layers or top only.")] = "all",
    as_json: JsonOut = False,
) -> None:
    """Resource statistics of a topology: nodes, links by kind, joints, colliders, connectivity."""
    check_choice("colliders", colliders, COLLIDERS)
    top = build_topology(kind, topology_params)
    emit(tp.resource_stats(top, colliders), as_json, f"{kind.value} topology")


def table1(
    cells: Annotated[tuple[int, int], typer.Option(help="Cells per side, x y.")] = (6, 7),
    spacing: Annotated[float, typer.Option(help="Node spacing S [m].")] = 1.0,
    as_json: JsonOut = False,
) -> None:
    """The paper's Table 1 (grid vs beehive) with equal-area and equal-node comparisons."""
    emit(tp.table1(cells, spacing), as_json, "Table 1: resources")


@topology_options()
def export(
    kind: KindArg,
    out: Annotated[Path, typer.Option(help="Output file: .obj, .ply, .json or .npz.")],
    topology_params: dict[str, Any],
    template: Annotated[
        Path | None, typer.Option(help="Start from node positions in a template JSON.")
    ] = None,
    as_json: JsonOut = False,
) -> None:
    """Export a topology as a surface mesh (OBJ, PLY) or a lossless description (JSON, NPZ)."""
    from springmesh import io

    top = build_topology(kind, topology_params)
    if template is not None:
        top = top.with_positions(io.load_template(template))
    path = io.export(top, out)
    emit({"out": str(path), "nodes": top.n_nodes, "triangles": len(top.triangles)}, as_json)


def register(app: typer.Typer) -> None:
    for command in (info, table1, export):
        app.command()(command)
