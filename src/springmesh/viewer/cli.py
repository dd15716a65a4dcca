"""Commands of the viewer and the gripper: `springmesh view`, `springmesh grasp`."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Annotated, Any

import typer

from springmesh.errors import ParameterError, check_int, check_positive

GRIPPERS = ("robotiq-2f85", "onrobot-rg2", "abb-smart")


def view(
    kind: Annotated[str, typer.Argument(help="Topology: grid, beehive or multilayer.")] = "grid",
    host: Annotated[str, typer.Option(help="Interface to serve on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Port (the next free one if taken; 0: any).")] = 8080,
    cells: Annotated[tuple[int, int], typer.Option(help="Cells per side, x y.")] = (20, 20),
    size: Annotated[tuple[float, float] | None, typer.Option(help="Base B and height H (m).")] = (
        20.0,
        20.0,
    ),
    spacing: Annotated[float | None, typer.Option(help="Node spacing (m).")] = None,
    layers: Annotated[int, typer.Option(help="Multilayer: layer count.")] = 2,
    joint: Annotated[str, typer.Option(help="spring or configurable.")] = "configurable",
    k: Annotated[float, typer.Option(help="Link stiffness [N/m].")] = 10.0,
    c: Annotated[float, typer.Option(help="Link damping [N s/m].")] = 1.0,
    node_mass: Annotated[float, typer.Option(help="Node mass (kg).")] = 0.01,
    node_gravity: Annotated[bool, typer.Option(help="Gravity on the nodes.")] = False,
    fixed: Annotated[str, typer.Option(help="perimeter, none, edge-xmin, ...")] = "perimeter",
    cube_mass: Annotated[float, typer.Option(help="Cube dropped at start (kg); 0: none.")] = 10.0,
    cube_edge: Annotated[float, typer.Option(help="Its edge (m).")] = 4.0,
    grasp: Annotated[
        str | None, typer.Option(help="Start with the grasp demo of this gripper.")
    ] = None,
    lite: Annotated[
        bool, typer.Option(help="No environment map or shadows: for browsers without a GPU.")
    ] = False,
    duration: Annotated[
        float | None, typer.Option(help="Stop after this many wall-clock seconds.")
    ] = None,
    steps: Annotated[int | None, typer.Option(help="Stop after this many simulated steps.")] = None,
    screenshot: Annotated[
        Path | None, typer.Option(help="On exit, write the last frame to this PNG.")
    ] = None,
    record: Annotated[
        Path | None, typer.Option(help="Record frames to this MP4 while running.")
    ] = None,
) -> None:
    """Serve the live viewer in the browser: the simulation runs at the material's fixed step."""
    from springmesh.viewer.app import ViewerApp, ViewerConfig

    if duration is not None:
        check_positive("duration", duration)
    if steps is not None:
        check_int("steps", steps, 1)
    if not 0 <= port <= 65535:
        raise ParameterError("port", port, "must be in 0..65535")
    config = ViewerConfig(
        kind=kind, cells=cells, size=size, spacing=spacing, layers=layers, joint=joint, k=k, c=c,
        node_mass=node_mass, node_gravity=node_gravity, fixed=fixed, cube_mass=cube_mass,
        cube_edge=cube_edge,
    )  # fmt: skip
    config.scene()  # a bad option is refused before the server starts
    app = ViewerApp(config, host=host, port=port, lite=lite)
    try:
        if grasp is not None:
            app.start_grasp(grasp, 0.10)
        if record is not None:
            app.g_rec_path.value = str(record)
            app.set_recording(True)
        typer.echo(f"springmesh viewer: {app.url}  (serving on {host}; Ctrl-C to stop)")
        with contextlib.suppress(KeyboardInterrupt):
            stats = app.run(duration=duration, steps=steps)
            typer.echo(
                f"simulated {stats['sim_time']:.2f} s in {stats['wall_time']:.2f} s "
                f"(real-time factor {stats['real_time_factor']:.2f})"
            )
        if screenshot is not None:
            typer.echo(f"screenshot: {app.screenshot(screenshot)}")
        if record is not None:
            typer.echo(f"video: {record}")
    finally:
        app.stop()


def grasp(
    gripper: Annotated[str, typer.Option(help="robotiq-2f85, onrobot-rg2 or abb-smart.")] = (
        "robotiq-2f85"
    ),
    lift: Annotated[float, typer.Option(help="Commanded lift of the hand (m).")] = 0.10,
    finger_speed: Annotated[
        float | None, typer.Option(help="Finger speed (m/s) (default: the gripper's maximum).")
    ] = None,
    cells: Annotated[tuple[int, int], typer.Option(help="Cloth cells per side.")] = (10, 10),
    size: Annotated[tuple[float, float], typer.Option(help="Cloth size (m).")] = (0.5, 0.5),
    k: Annotated[float, typer.Option(help="Cloth link stiffness [N/m].")] = 50.0,
    profile: Annotated[str, typer.Option(help="Engine profile: unity or accurate.")] = "unity",
    video: Annotated[Path | None, typer.Option(help="Write the sequence to this MP4.")] = None,
    fps: Annotated[float, typer.Option(help="Video frames per second.")] = 25.0,
    width: Annotated[int, typer.Option(help="Video width (px).")] = 640,
    height: Annotated[int, typer.Option(help="Video height (px).")] = 480,
    out: Annotated[Path | None, typer.Option(help="Write the JSON summary here.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="JSON summary on stdout.")] = False,
) -> None:
    """Run the scripted grasp headless: open, approach, close on a cloth corner, lift and
    rotate, open, retreat. The cloth is held by contact and friction only."""
    import json

    from springmesh.cli import emit
    from springmesh.engines.physx import PhysxSimulation
    from springmesh.gripper import GraspRun, cloth_scene, preset
    from springmesh.io import atomic_write_text

    spec = preset(gripper)
    check_positive("lift", lift)
    if video is not None and video.suffix.lower() != ".mp4":
        raise ParameterError("video", str(video), "must end in .mp4")
    sim = PhysxSimulation(cloth_scene(cells, size, k=k), profile=profile)
    sim.step(30)  # let the cloth settle on the ground
    run = GraspRun(sim, spec, lift=lift, finger_speed=finger_speed)
    result = run.run() if video is None else _grasp_video(run, video, fps, width, height)
    data: dict[str, Any] = result.to_dict()
    if video is not None:
        data["video"] = str(video)
    if out is not None:
        atomic_write_text(out, json.dumps(data, indent=2))
        data["out"] = str(out)
    emit(data, as_json, f"grasp ({spec.name})")


def _grasp_video(run: Any, path: Path, fps: float, width: int, height: int) -> Any:
    import numpy as np

    from springmesh.viewer.render import FrameData, Renderer, video

    sim = run.sim
    renderer = Renderer(width, height)
    renderer.fit(np.vstack([sim.node_positions(), run.target + [0, 0, run.lift + 0.1]]))
    top = sim.scene.topology
    state = {"next": sim.time}
    z_range = (float(sim.scene.ground.height), float(run.target[2] + run.lift))

    def frame() -> np.ndarray:
        c, q, h = run.gripper.boxes()
        colors = np.array([[0.35, 0.35, 0.4], [0.35, 0.35, 0.4], [0.2, 0.2, 0.24]])
        return renderer.render(
            FrameData(
                sim.node_positions(), top.triangles, box_centres=c, box_quats=q, box_halves=h,
                box_colors=colors, ground=sim.scene.ground.height, color_range=z_range,
                caption=f"{run.spec.name}  t = {sim.time:5.2f} s  {run.phase_name}",
            )
        )  # fmt: skip

    with video(path, fps) as w:
        w.add(frame())

        def on_step(r: Any) -> None:
            if sim.time >= state["next"] + 1 / fps - 1e-9:
                state["next"] += 1 / fps
                w.add(frame())

        result = run.run(on_step)
    return result


def register(app: typer.Typer) -> None:
    """Add the viewer's and gripper's commands to the springmesh app."""
    app.command()(view)
    app.command()(grasp)
