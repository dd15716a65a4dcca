"""Commands on topologies alone: info, table1, export."""

from pathlib import Path
from typing import Annotated, Any

import typer

from springmesh import topology as tp
from springmesh.cli.options import (
    JsonOut,
    KindArg,
    KindOrPreset,
    PresetOpt,
    apply_preset,
    build_topology,
    material_options,
    parse_assignments,
    topology_options,
)
from springmesh.cli.output import emit
from springmesh.errors import ParameterError, check_choice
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
@material_options()
def export(
    ctx: typer.Context,
    out: Annotated[
        Path,
        typer.Option(
            help="Output file: .obj, .ply, .json, .npz, .xml (MuJoCo MJCF), or .usd, .usda, "
            ".usdc (OpenUSD)."
        ),
    ],
    topology_params: dict[str, Any],
    material: dict[str, Any],
    template: Annotated[
        Path | None, typer.Option(help="Start from node positions in a template JSON.")
    ] = None,
    cube_mass: Annotated[
        float,
        typer.Option(help="MJCF and USD: a load cube of this mass [kg] above the mesh; 0: none."),
    ] = 0.0,
    cube_edge: Annotated[float, typer.Option(help="MJCF and USD: the load cube's edge [m].")] = 1.0,
    ground: Annotated[
        float | None, typer.Option(help="MJCF and USD: a ground plane at this height [m].")
    ] = None,
    mujoco_option: Annotated[
        list[str] | None,
        typer.Option(help="MJCF: a mujoco engine option, KEY=VALUE (repeat)."),
    ] = None,
    gripper: Annotated[
        str | None,
        typer.Option(
            help="MJCF: this gripper's own model beside the material, open above the cloth's "
            "corner (a mocap root, its actuators, keyframe grasp_start), under the mujoco "
            "engine's grasp options (docs/grippers.md)."
        ),
    ] = None,
    usd_physics: Annotated[
        bool,
        typer.Option(
            help="USD: the paper's construction for PhysX readers (nodes as rigid bodies, "
            "links as joints, the cube and ground), beside the surface mesh."
        ),
    ] = False,
    usd_nodes: Annotated[
        bool, typer.Option(help="USD: the node spheres as points, beside the surface mesh.")
    ] = False,
    kind: KindOrPreset = None,
    preset: PresetOpt = None,
    as_json: JsonOut = False,
) -> None:
    """Export a topology as a surface mesh (OBJ, PLY, USD) or a lossless description (JSON,
    NPZ), or the material (topology, material, optional ground and cube) as MuJoCo MJCF (.xml)
    or, with --usd-physics, as the paper's construction in UsdPhysics (docs/usd.md).

    The defaults are the paper's bed (its edge fixed, no gravity on the nodes, node spheres as
    wide as the spacing): for a cloth to grasp, start from --preset cloth. For a grasp the
    flags that matter are --fixed none (a free piece), --node-gravity, --radius (the contact
    spheres: thin for a cloth, yet wide enough that a pad cannot slip between them),
    --friction, and --k with --node-mass (stiff and light wants the msd engine)."""
    from springmesh import io
    from springmesh.io import usd

    io.check_writable(out, (*io.SUFFIXES, ".xml", *usd.USD_SUFFIXES))  # before anything is built
    suffix = out.suffix.lower()
    # An option the format cannot use is refused by name, not ignored.
    for flag, given, formats in (
        ("--mujoco-option", bool(mujoco_option), (".xml",)),
        ("--gripper", gripper is not None, (".xml",)),
        ("--usd-physics", usd_physics, usd.USD_SUFFIXES),
        ("--usd-nodes", usd_nodes, usd.USD_SUFFIXES),
        ("--cube-mass", cube_mass != 0.0, (".xml", *usd.USD_SUFFIXES)),
        ("--ground", ground is not None, (".xml", *usd.USD_SUFFIXES)),
    ):
        if given and suffix not in formats:
            raise ParameterError(flag.lstrip("-"), str(out), f"is for {', '.join(formats)} output")
    kind, (cube_mass, cube_edge), ground = apply_preset(
        ctx, preset, kind, topology_params, material, (cube_mass, cube_edge), ground
    )
    top = build_topology(kind, topology_params)
    if template is not None:
        positions = io.load_template(template)
        why = io.template_shape_error(top, positions)
        if why is not None:
            raise ParameterError("template", str(template), why)
        top = top.with_positions(positions)
    if suffix in io.SUFFIXES:
        path = io.export(top, out)
        emit({"out": str(path), "nodes": top.n_nodes, "triangles": len(top.triangles)}, as_json)
        return
    from springmesh.engines import make_options
    from springmesh.engines.mujoco import mjcf
    from springmesh.errors import check_positive
    from springmesh.material import Material
    from springmesh.scene import Box, Ground, Scene

    check_positive("cube_mass", cube_mass, allow_zero=True)
    check_positive("cube_edge", cube_edge)
    objects = (Box(edge=cube_edge, mass=cube_mass, name="cube"),) if cube_mass > 0 else ()
    floor = Ground(height=ground) if ground is not None else None
    scene = Scene(top, Material().replace(**material), objects, ground=floor)
    if suffix in usd.USD_SUFFIXES:
        if usd_physics:
            from springmesh.engines.physx.usd_physics import write_physics

            path = write_physics(scene, out)
        else:
            radius = scene.material.radius(top) if usd_nodes else None
            path = usd.write_mesh(top, out, node_radius=radius)
        data = {"out": str(path), "nodes": top.n_nodes, "triangles": len(top.triangles)}
        if usd_physics:
            data["joints"] = len(mjcf.built_links(scene))
        emit(data, as_json)
        return
    given = parse_assignments("--mujoco-option", mujoco_option or [])
    if gripper is not None:  # what the engine grasps a cloth with (GRASP_OPTIONS), unless told
        from springmesh.engines import grasp_options

        given = {**grasp_options("mujoco"), **given}
    opts = make_options("mujoco", given)
    if gripper is None:
        io.atomic_write_text(out, mjcf.scene_xml(scene, opts))
    else:
        from springmesh.gripper import preset as gripper_preset
        from springmesh.gripper.mjcf import scene_with_gripper

        io.atomic_write_text(out, scene_with_gripper(scene, gripper_preset(gripper), opts))
    built = len(mjcf.built_links(scene))
    data = {"out": str(out), "nodes": top.n_nodes, "links": built}
    if gripper is not None:
        data["gripper"] = gripper
    emit(data, as_json)


def register(app: typer.Typer) -> None:
    for command in (info, table1, export):
        app.command()(command)
