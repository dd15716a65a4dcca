"""The scripted grasp, headless (springmesh grasp), and the grippers it can use
(springmesh grippers)."""

from pathlib import Path
from typing import Annotated, Any

import typer

from springmesh.cli.options import checked_engine_options, engine_options
from springmesh.cli.output import emit
from springmesh.errors import check_positive
from springmesh.gripper import GRIPPERS


@engine_options()
def grasp(
    engine: str,
    engine_opts: dict[str, Any],
    gripper: Annotated[str, typer.Option(help="Gripper: " + ", ".join(GRIPPERS) + ".")] = (
        GRIPPERS[0]
    ),
    lift: Annotated[float, typer.Option(help="Commanded lift of the hand [m].")] = 0.10,
    finger_speed: Annotated[
        float | None,
        typer.Option(help="Finger speed [m/s] (default: the gripper's maximum)."),
    ] = None,
    grip_force: Annotated[
        float | None,
        typer.Option(
            help="Grip force [N]: the fingers close until the pads squeeze with it, then hold "
            "it (within the gripper's range, `springmesh grippers`; default 20 N)."
        ),
    ] = None,
    whole_model: Annotated[
        bool | None,
        typer.Option(
            "--whole-model/--pad-boxes",
            help="Simulate the gripper's model whole (every collision geom, on its own "
            "joints) or only its two pads as kinematic boxes. Default: whole where the "
            "engine can (mujoco), else pad boxes.",
        ),
    ] = None,
    cells: Annotated[tuple[int, int], typer.Option(help="Cloth cells per side.")] = (10, 10),
    size: Annotated[tuple[float, float], typer.Option(help="Cloth size [m].")] = (0.5, 0.5),
    k: Annotated[float, typer.Option(help="Cloth link stiffness [N/m].")] = 50.0,
    video: Annotated[Path | None, typer.Option(help="Write the sequence to this MP4.")] = None,
    fps: Annotated[float, typer.Option(help="Video (and USD) frames per second.")] = 25.0,
    width: Annotated[int, typer.Option(help="Video width (px).")] = 640,
    height: Annotated[int, typer.Option(help="Video height (px).")] = 480,
    usd: Annotated[
        Path | None,
        typer.Option(
            help="Write the sequence as a USD run (.usd, .usda, .usdc): the cloth, the pads "
            "and their time samples at --fps (docs/usd.md)."
        ),
    ] = None,
    out: Annotated[Path | None, typer.Option(help="Write the JSON summary here.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="JSON summary on stdout.")] = False,
) -> None:
    """Run the scripted grasp headless: open, approach, close on a cloth corner, lift and
    rotate, open, retreat. The cloth is held by contact and friction only; the engine needs
    kinematic bodies (see `springmesh engines`)."""
    import json

    from springmesh.gripper import cloth_scene, preset, start_grasp
    from springmesh.gripper.script import grasp_options
    from springmesh.io import atomic_write_text

    spec = preset(gripper)
    check_positive("lift", lift)
    from springmesh.io import check_writable

    if video is not None:
        check_writable(video, (".mp4",), "video")
    if out is not None:
        check_writable(out, (".json",))
    check_positive("fps", fps)
    if usd is not None:
        from springmesh.io.usd import check_usd_path

        check_usd_path(usd, "usd")
    opts = checked_engine_options(engine, grasp_options(engine, engine_opts))
    scene = cloth_scene(cells, size, k=k)
    run = start_grasp(
        spec, lift, finger_speed, engine, opts, scene=scene, grip_force=grip_force,
        whole_model=whole_model,
    )  # fmt: skip
    recorder = None
    if usd is not None:
        from springmesh.io.usd import Recorder

        recorder = Recorder(
            run.sim, fps, pad_half_size=spec.pad_half_size, parts=spec.table.visuals,
            part_poses=run.gripper.visual_poses,
        )  # fmt: skip
        recorder.offer()
    on_step = None if recorder is None else (lambda r: recorder.offer(r.sim))
    if video is None:
        result = run.run(on_step)
    else:
        from springmesh.viewer.capture import record_grasp

        result = record_grasp(run, video, fps, width, height, also=on_step)
    data: dict[str, Any] = {**result.to_dict(), "engine": engine, "options": opts}
    if video is not None:
        data["video"] = str(video)
    if recorder is not None:
        data["usd"] = str(recorder.write(usd, "usd"))
        data["usd_frames"] = recorder.frames
    if out is not None:
        atomic_write_text(out, json.dumps(data, indent=2))
        data["out"] = str(out)
    emit(data, as_json, f"grasp ({spec.name})")


def grippers(
    as_json: Annotated[bool, typer.Option("--json", help="JSON on stdout.")] = False,
) -> None:
    """The grippers: each one's model (source file, package and version, license) or its
    box-pad preset, its stroke [m], speed [m/s], grip force range [N] and pads."""
    from springmesh.gripper import GRIPPERS, preset

    rows = [preset(name).describe() for name in GRIPPERS]
    if as_json:
        emit(rows, True)
        return
    span = lambda v, scale, unit: f"{v[0] * scale:.3g}-{v[1] * scale:.4g} {unit}"  # noqa: E731
    emit(
        [
            {
                "name": r["name"],
                "source": Path(r["source"]).name if "source" in r else "- (data sheet)",
                "package": f"{r['package']} {r['version']}" if "package" in r else "-",
                "license": r.get("license", "-"),
                "stroke": span(r["stroke"], 1000, "mm"),
                "speed": span(r["speed"], 1000, "mm/s"),
                "force": span(r["force"], 1, "N"),
                "pads": r["pads"],
            }
            for r in rows
        ],
        False,
        "grippers",
    )


def register(app: typer.Typer) -> None:
    app.command()(grasp)
    app.command()(grippers)
