"""Offscreen frames of a simulation (with its grasp, if one runs), screenshots and recordings.

:func:`draw_frame` is the one drawing of a frame: the viewer's screenshots and recordings and
``springmesh grasp --video`` (:func:`record_grasp`) all go through it.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from springmesh.engines import Simulation, Tearing
from springmesh.errors import ParameterError
from springmesh.gripper import GraspResult, GraspRun
from springmesh.measure import intact_triangles
from springmesh.viewer.config import Show
from springmesh.viewer.look import boxes, finger_triangles, height_range, view_points
from springmesh.viewer.render import FrameData, Renderer, VideoWriter, write_png

RECORD_FPS = 25.0  # viewer recordings: frames per simulated second


def fitted_renderer(
    sim: Simulation, grasp: GraspRun | None = None, width: int = 640, height: int = 480
) -> Renderer:
    """A renderer whose camera frames the mesh (and the grasp's reach) and then stays put."""
    r = Renderer(width, height)
    r.fit(view_points(sim.state(), sim.scene, grasp))
    return r


def draw_frame(
    renderer: Renderer, sim: Simulation, grasp: GraspRun | None = None, show: Show | None = None
) -> np.ndarray:
    """The simulation now, with its objects and the gripper of ``grasp``: (H, W, 3) uint8.
    ``show``: what to draw besides the surface (default: the objects and the gripper)."""
    show = show or Show()
    state = sim.state()
    scene = sim.scene
    # with the model's own fingers drawn, the pads and the palm are theirs to show
    fingers, finger_rgb = np.zeros((0, 3, 3)), np.zeros((0, 3))
    if grasp is not None and show.objects:
        fingers, finger_rgb = finger_triangles(grasp)
    centres, quats, halves, colors = boxes(sim, state, grasp, gripper=len(fingers) == 0)
    if not show.objects:
        centres, quats, halves, colors = (a[:0] for a in (centres, quats, halves, colors))
    caption = f"t = {state.time:5.2f} s"
    if grasp is not None:
        caption = f"{grasp.spec.name}  {caption}  {grasp.phase_name}"
    top = scene.topology
    broken = sim.broken_links() if isinstance(sim, Tearing) else None
    intact = intact_triangles(top.triangles, top.links, broken)
    links = top.links if broken is None else top.links[~broken]
    return renderer.render(
        FrameData(
            state.node_positions, top.triangles[intact],
            links=links if show.links else None, show_nodes=show.nodes,
            box_centres=centres, box_quats=quats, box_halves=halves, box_colors=colors,
            solid_triangles=fingers, solid_colors=finger_rgb,
            ground=scene.ground.height if scene.ground is not None else None,
            caption=caption, color_range=height_range(scene, grasp),
        )
    )  # fmt: skip


class Recording:
    """An MP4 of frames taken every 1/fps of simulated time: :meth:`offer` after each step."""

    def __init__(self, path: str | os.PathLike, fps: float, start_time: float) -> None:
        self.fps = float(fps)
        self.writer = VideoWriter(path, self.fps)  # checks the name and the rate
        self.next_time = float(start_time)

    @property
    def path(self) -> Path:
        return self.writer.path

    @property
    def frames(self) -> int:
        return self.writer.frames

    def restart(self, time: float) -> None:
        """The simulated clock started again (a new simulation): the next frame is due now."""
        self.next_time = float(time)

    def offer(self, time: float, draw: Callable[[], np.ndarray]) -> bool:
        """Add a frame drawn by ``draw`` if one is due at simulated ``time``."""
        if time < self.next_time - 1e-9:
            return False
        self.writer.add(draw())
        self.next_time += 1 / self.fps
        return True

    def close(self) -> Path:
        return self.writer.close()

    def abort(self) -> None:
        self.writer.abort()


class UsdRecording:
    """A USD run (``springmesh.io.usd.Recorder``) behind the Recording interface: the viewer's
    capture to a .usd, .usda or .usdc name. Its frames are the simulation's state, not
    drawn images; one file holds one simulation's mesh, so a new simulation ends it."""

    def __init__(
        self,
        path: str | os.PathLike,
        fps: float,
        sim: Simulation,
        pad_half_size=None,
        grasp: GraspRun | None = None,
    ):
        from springmesh.io.usd import Recorder, check_usd_path

        self._path = check_usd_path(path, "record")
        parts = grasp.spec.table.visuals if grasp is not None else ()
        poses = grasp.gripper.visual_poses if grasp is not None else None
        self.recorder = Recorder(sim, fps, pad_half_size, parts, poses)

    @property
    def path(self) -> Path:
        return self._path

    @property
    def frames(self) -> int:
        return self.recorder.frames

    def offer(self, time: float, draw: Callable[[], np.ndarray]) -> bool:
        before = self.recorder.frames
        self.recorder.offer()
        return self.recorder.frames > before

    def close(self) -> Path:
        return self.recorder.write(self._path, "record")

    def abort(self) -> None:
        """Nothing is on disk until close."""


def record_grasp(
    run: GraspRun,
    path: str | os.PathLike,
    fps: float = 25.0,
    width: int = 640,
    height: int = 480,
    also: Callable[[GraspRun], None] | None = None,
) -> GraspResult:
    """Run the grasp to its end, writing it to an MP4 (nothing is left on failure); ``also``
    is called after every step too (a USD recorder)."""
    sim = run.sim
    renderer = fitted_renderer(sim, run, width, height)
    rec = Recording(path, fps, sim.time)

    def draw() -> np.ndarray:
        return draw_frame(renderer, sim, run)

    try:
        rec.offer(sim.time, draw)

        def on_step(r: GraspRun) -> None:
            rec.offer(sim.time, draw)
            if also is not None:
                also(r)

        result = run.run(on_step)
    except BaseException:
        rec.abort()
        raise
    rec.close()
    return result


class Capture:
    """The viewer's offscreen output: one renderer per simulation, a PNG now, an MP4 (or a
    USD run) while recording. File names are relative to ``out_dir``."""

    def __init__(self, out_dir: str | os.PathLike) -> None:
        self.out_dir = Path(out_dir)
        self.renderer: Renderer | None = None
        self.recording: Recording | UsdRecording | None = None

    def path(self, name: str | os.PathLike, name_only: bool = False) -> Path:
        """Where a capture goes: ``name`` in the output folder (a path as given, from the
        command line). ``name_only``: a file name and nothing else, always in the output
        folder; the panel's, which can be a remote user's who must not write anywhere."""
        p = Path(name)
        if name_only and (p.name != str(name) or p.name in ("", ".", "..")):
            raise ParameterError(
                "capture", str(name), f"must be a file name (it is written in {self.out_dir})"
            )
        if p.is_absolute():
            return p
        self.out_dir.mkdir(parents=True, exist_ok=True)
        return self.out_dir / p

    def new_simulation(self, time: float) -> None:
        """Frame the next one afresh; a video goes on from the new clock, a USD run (one
        mesh a file) is written and ends."""
        self.renderer = None
        if isinstance(self.recording, UsdRecording):
            self.stop()
        elif self.recording is not None:
            self.recording.restart(time)

    def frame(
        self,
        sim: Simulation,
        grasp: GraspRun | None,
        show: Show,
        width: int = 640,
        height: int = 480,
    ) -> np.ndarray:
        r = self.renderer
        if r is None or (r.width, r.height) != (width, height):
            r = self.renderer = fitted_renderer(sim, grasp, width, height)
        return draw_frame(r, sim, grasp, show)

    def screenshot(
        self, name: str | os.PathLike, image: np.ndarray, name_only: bool = False
    ) -> Path:
        return write_png(self.path(name, name_only), image)

    def start(
        self,
        name: str | os.PathLike,
        time: float,
        name_only: bool = False,
        sim: Simulation | None = None,
        pad_half_size=None,
        grasp: GraspRun | None = None,
    ) -> Recording | UsdRecording:
        """Record to ``name``: an MP4, or with a USD suffix the run's state (needs ``sim``;
        ``grasp``: its gripper model's finger meshes too)."""
        from springmesh.io.usd import USD_SUFFIXES

        path = self.path(name, name_only)
        if path.suffix.lower() in USD_SUFFIXES and sim is not None:
            self.recording = UsdRecording(path, RECORD_FPS, sim, pad_half_size, grasp)
        else:
            self.recording = Recording(path, RECORD_FPS, time)
        return self.recording

    def stop(self) -> Recording | UsdRecording | None:
        rec, self.recording = self.recording, None
        if rec is not None:
            rec.close()
        return rec
