"""Commands between springs and materials: material (forward), calibrate (inverse)."""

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
from springmesh.errors import ParameterError, check_positive

MEASURE_STRAIN = 0.002  # the patch tests' strain: small, far from any nonlinearity


@topology_options()
@material_options()
@engine_options(engine="msd")
def material(
    kind: KindArg,
    topology_params: dict[str, Any],
    material: dict[str, Any],
    engine: str,
    engine_opts: dict[str, Any],
    thickness: Annotated[
        float | None, typer.Option(help="Also give bulk E, G and density for this thickness [m].")
    ] = None,
    measure: Annotated[
        bool, typer.Option("--measure", help="Also measure them on patches on --engine.")
    ] = False,
    width: Annotated[int, typer.Option(help="--measure: the patches' width in cells.")] = 20,
    as_json: JsonOut = False,
) -> None:
    """The continuum constants of a lattice and material: membrane stiffness E·t along x, y and
    45°, Poisson's ratio, shear stiffness, areal density, bending stiffness, anisotropy. By
    lattice homogenisation; with --measure also by uniaxial and shear tests of free patches,
    and a cantilever for the bending stiffness, on an engine (docs/calibration.md)."""
    from springmesh.calibration import homogenise
    from springmesh.material import Material

    if thickness is not None:
        check_positive("thickness", thickness)
    if width < 2 or width > 200:
        raise ParameterError("width", width, "must be an integer from 2 to 200 cells")
    params = dict(topology_params)
    if params.get("cells") is None and params.get("size") is None:
        params["cells"] = (6, 6)  # the constants do not depend on the mesh's extent
    top = build_topology(kind, params)
    mat = Material().replace(**material)
    opts = checked_engine_options(engine, engine_opts) if engine_opts else None
    c = homogenise(top, mat)
    data = c.to_dict(thickness)
    notes = data.pop("notes")
    if measure:
        from springmesh.calibration.patch import measure as run_patches

        if not c.youngs_x > 0:
            raise ParameterError("measure", kind.value, "this lattice has no stiffness to measure")
        build = {k: v for k, v in params.items() if k not in ("cells", "size") and v is not None}
        build["spacing"] = top.spacing
        r = run_patches(kind.value, build, mat, width, MEASURE_STRAIN * c.youngs_x, engine, opts)
        data["measured"] = {
            "engine": engine,
            "width_cells": width,
            "membrane_stiffness_x": r.membrane_stiffness_x,
            "membrane_stiffness_y": r.membrane_stiffness_y,
            "poisson": r.poisson,
            "shear_stiffness": r.shear_stiffness,
            "settled": r.settled,
        }
        if c.bending_x > 0:  # a cantilever of the same lattice under its own weight
            from springmesh import topology as tp
            from springmesh.calibration.validate import cantilever_tip
            from springmesh.engines import precise_options

            strip = tp.build(kind.value, **build, cells=(width, width))
            held = mat.replace(fixed="edge-xmin")
            run_opts = precise_options(engine) if opts is None else opts
            w, w_theory = cantilever_tip(strip, held, homogenise(top, held), width, engine,
                                         run_opts)  # fmt: skip
            data["measured"]["bending_stiffness_x"] = c.bending_x * w_theory / w
    data["notes"] = notes
    if as_json:
        emit(data, True)
        return
    show = {k: v for k, v in data.items() if k not in ("membrane_matrix", "bending_matrix")}
    measured = show.pop("measured", None)
    show.pop("notes")
    emit(show, False, f"continuum constants of the {kind.value}")
    if measured:
        emit(measured, False, f"measured on {engine}")
    for n in notes:
        typer.echo(f"note: {n}")


def calibrate(
    youngs: Annotated[float | None, typer.Option(help="Young's modulus E [Pa].")] = None,
    thickness: Annotated[float | None, typer.Option(help="Thickness t [m].")] = None,
    poisson: Annotated[float | None, typer.Option(help="Poisson's ratio ν.")] = None,
    density: Annotated[float | None, typer.Option(help="Density ρ [kg/m³].")] = None,
    bending: Annotated[
        float | None, typer.Option(help="Bending stiffness D [N m] (default: E t³/(12(1-ν²))).")
    ] = None,
    topology: Annotated[str | None, typer.Option(help="grid, beehive or multilayer.")] = None,
    spacing: Annotated[float | None, typer.Option(help="Node spacing S [m].")] = None,
    joint: Annotated[
        str | None, typer.Option(help="spring (axial Spring Joints) or configurable (bending).")
    ] = None,
    layers: Annotated[
        int | None, typer.Option(help="multilayer: layers through the thickness.")
    ] = None,
    isotropic: Annotated[
        bool, typer.Option("--isotropic", help="grid: diagonals at k/2 (ν = 1/3), isotropic.")
    ] = False,
    preset: Annotated[
        str | None, typer.Option(help="Start from a preset: cotton, silicone or foam.")
    ] = None,
    fit: Annotated[
        Path | None, typer.Option(help="Fit a pad to this force-indentation CSV (depth, force).")
    ] = None,
    pad_size: Annotated[float, typer.Option(help="--fit: the pad's side [m].")] = 0.1,
    pad_cells: Annotated[int, typer.Option(help="--fit: the pad's cells per side.")] = 8,
    punch: Annotated[float, typer.Option(help="--fit: the flat square punch's edge [m].")] = 0.02,
    interlayer_ratio: Annotated[
        float | None, typer.Option(help="--fit: hold k_interlayer / k at this (fit k only).")
    ] = None,
    engine: Annotated[str, typer.Option(help="--fit: the engine in the loop.")] = "msd",
    plot: Annotated[
        Path | None, typer.Option(help="--fit: write measured against simulated here (.png).")
    ] = None,
    as_json: JsonOut = False,
) -> None:
    """The springs for a material: link stiffness, diagonal factor, node mass, angular and
    interlayer stiffness. Says what the lattice cannot represent, and checks its answer by
    homogenising what it chose. With --fit: a pad's k and k_interlayer fitted to a measured
    indentation curve, with the engine in the loop (docs/calibration.md)."""
    if fit is not None:
        _fit(fit, pad_size, thickness, pad_cells, layers, punch, interlayer_ratio, engine,
             plot, as_json)  # fmt: skip
        return
    from springmesh.calibration import PRESETS, Target
    from springmesh.calibration import calibrate as run
    from springmesh.calibration import preset as get

    given = {"youngs": youngs, "thickness": thickness, "poisson": poisson, "density": density,
             "bending": bending}  # fmt: skip
    if preset is not None:
        p = get(preset)
        base = {k: getattr(p.target, k) for k in given}
        target = Target(**{**base, **{k: v for k, v in given.items() if v is not None}})
        topology = topology or p.topology
        joint = joint or p.joint
        spacing = spacing or p.spacing
    else:
        missing = [k for k in ("youngs", "thickness", "poisson", "density") if given[k] is None]
        if missing:
            raise ParameterError(
                missing[0], None, "is needed (or --preset: " + ", ".join(PRESETS) + ")"
            )
        target = Target(**given)
    if spacing is None:
        raise ParameterError("spacing", None, "is needed: the node spacing S [m]")
    c = run(target, topology or "grid", spacing, joint or "spring", layers, isotropic)
    data = c.to_dict()
    if preset is not None:
        data["preset"] = get(preset).to_dict()
    if as_json:
        emit(data, True)
        return
    mat = c.material
    keys = ("joint", "spring_model", "k", "c", "node_mass", "angular_stiffness",
            "angular_damping", "k_interlayer", "freeze_rotation")  # fmt: skip
    emit({**c.topology, **{k: mat[k] for k in keys if mat.get(k) is not None}}, False,
         "springs")  # fmt: skip
    emit(data["comparison"], False, "asked and achieved")
    for n in c.notes:
        typer.echo(f"note: {n}")
    if preset is not None:
        typer.echo(f"source: {get(preset).source}")


def _fit(path, size, thickness, cells, layers, punch, ratio, engine, plot, as_json) -> None:
    from springmesh import io
    from springmesh.calibration import fit as f
    from springmesh.engines import ENGINES
    from springmesh.errors import check_choice

    check_choice("engine", engine, ENGINES)
    if plot is not None:
        io.check_writable(plot, (".png",), "plot")
    setup = f.Indentation(
        size=size, thickness=0.02 if thickness is None else thickness, cells=cells,
        layers=3 if layers is None else layers, punch=punch,
    )  # fmt: skip
    depths, forces = f.read_curve(path)
    result = f.fit(depths, forces, setup, engine, ratio=ratio)
    if plot is not None:
        f.plot(result, plot)
    data = {"k": result.k, "sigma_k": result.sigma_k, "k_interlayer": result.k_interlayer,
            "sigma_k_interlayer": result.sigma_k_interlayer,
            "rms_residual": result.rms_residual, "relative_residual": result.relative_residual,
            "curves_simulated": result.curves, "engine": engine,
            "setup": {k: v for k, v in vars(setup).items()}}  # fmt: skip
    if plot is not None:
        data["plot"] = str(plot)
    if as_json:
        emit(data | {"depths": result.depths, "measured": result.measured,
                     "simulated": result.simulated}, True)  # fmt: skip
        return
    emit(
        {
            "k [N/m]": result.k,
            "σ of k [N/m]": result.sigma_k,
            "k_interlayer [N/m]": result.k_interlayer,
            "σ of k_interlayer [N/m]": result.sigma_k_interlayer,
            "rms residual [N]": result.rms_residual,
            "relative residual (of the rms force)": result.relative_residual,
            "curves simulated": result.curves,
            "engine": engine,
        },
        False,
        f"fit to {path}",
    )
    # The pad assumed changes the answer (a thicker pad needs other springs): say it.
    emit(
        {
            "side [m] (--pad-size)": setup.size,
            "thickness [m] (--thickness)": setup.thickness,
            "cells per side (--pad-cells)": setup.cells,
            "layers (--layers)": setup.layers,
            "punch edge [m] (--punch)": setup.punch,
            "node collider radius [m]": setup.radius_factor * setup.size / setup.cells,
        },
        False,
        "the pad assumed (a pad on a table, a square punch at its centre)",
    )
    k, kv = f"{result.k:.6g}", f"{result.k_interlayer:.6g}"
    c, side, n = setup.cells, f"{setup.size:g}", setup.layers
    sep = f"{setup.thickness / (setup.layers - 1):.6g}"
    radius = f"{setup.radius_factor * setup.size / setup.cells:.6g}"
    typer.echo(
        f"use it: springmesh simulate multilayer --cells {c} {c} --size {side} {side} "
        f"--layers {n} --separation {sep} --spring-model axial --k {k} "
        f"--material k_interlayer={kv} --material collider_radius={radius} "
        "--material fixed=none --material freeze_bottom_layer=true"
    )
    typer.echo(
        "or in Python: springmesh.calibration.fit.Indentation("
        f"size={setup.size:g}, thickness={setup.thickness:g}, cells={setup.cells}, "
        f"layers={setup.layers}, punch={setup.punch:g}).material(k={k}, k_interlayer={kv}), "
        "on its .topology()"
    )


def register(app: typer.Typer) -> None:
    app.command()(material)
    app.command()(calibrate)
    app.command()(validate)


@engine_options(engine="msd")
def validate(
    engine: str,
    engine_opts: dict[str, Any],
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("validation"),
    cells: Annotated[
        list[int] | None, typer.Option(help="Cells per side (repeat; default 5 10 20 40).")
    ] = None,
    case: Annotated[
        list[str] | None, typer.Option(help="Only these cases (repeat; default: all).")
    ] = None,
    progress: Annotated[bool, typer.Option(help="Say which case runs, on stderr.")] = True,
    workers: Annotated[int, typer.Option(help="Cases running at once.")] = 1,
    as_json: JsonOut = False,
) -> None:
    """The lattice against continuum mechanics: patch tests, membranes (Hencky, point load,
    pretension, vibration), a Configurable Joint cantilever and a pad in bending, at several
    resolutions, on --engine. Writes OUT/validation.md with plots (docs/calibration.md)."""
    from springmesh.calibration import validate as v

    opts = checked_engine_options(engine, engine_opts) if engine_opts else None
    if workers < 1:
        raise ParameterError("workers", workers, "must be >= 1")
    path = v.run(
        out, engine, opts, cells or v.DEFAULT_CELLS, case, progress and not as_json, workers
    )
    emit({"report": str(path), "engine": engine}, as_json)
