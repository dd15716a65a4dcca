"""The live viewer: a viser server showing a running simulation, with a runtime panel.

ViewerApp puts the pieces together: the session (session.py) owns the simulation and its
loop, the panel (panel.py) asks for actions, the scene sync (sync.py) shows the state in the
browser, the capture (capture.py) draws it offscreen. Everything goes through the engine
protocol (springmesh.engines): dropping, pinning and dragging need an engine with run-time
edits, the grasp one with kinematic bodies.
"""

from __future__ import annotations

import collections
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from springmesh.engines import RuntimeEdits, Simulation, build
from springmesh.errors import ParameterError, UnsupportedSceneError, check_positive
from springmesh.gripper import GraspRun, preset
from springmesh.gripper import start_grasp as grasp_demo
from springmesh.gripper.script import grasp_options
from springmesh.scene import Box
from springmesh.viewer.capture import Capture
from springmesh.viewer.config import ViewerConfig, node_index
from springmesh.viewer.panel import Panel
from springmesh.viewer.session import Chart, Session
from springmesh.viewer.sync import SceneSync

PANEL_PERIOD = 0.5  # [s] between status and chart updates
MAX_LIFT = 0.3  # [m] the demo cloth's reach
REPEAT_PAUSE = 3.0  # [s] of wall time between the end of a repeating grasp demo and the next


def build_simulation(config: ViewerConfig) -> Simulation:
    """The simulation ``config`` describes; raises (ParameterError, ...) on a bad value."""
    return build(config.scene(), config.engine, config.options)


class ViewerApp:
    """A simulation served live to the browser. Create, then :meth:`run` (blocking) or
    :meth:`start` (a background thread) and :meth:`stop`.

    The methods named after panel actions (drop_cube, pin, pick, ...) act at once and belong
    on the loop thread; other threads :meth:`request` them, or :meth:`press` a panel action.
    """

    def __init__(
        self,
        config: ViewerConfig | None = None,
        host: str = "127.0.0.1",
        port: int = 8080,
        out_dir: str | Path = ".",
        verbose: bool = False,
        lite: bool = False,
    ) -> None:
        import viser

        self.config = config or ViewerConfig()
        sim = build_simulation(self.config)  # a bad config raises before the server starts
        self.out_dir = Path(out_dir)
        self.messages: collections.deque[str] = collections.deque(maxlen=200)  # newest last
        self.selected: int | None = None  # the node picked or typed
        self.dragging = False
        self._drag_was_pinned = False  # the dragged node's pin before the drag
        self._panel_sent = 0.0
        self._repeat: tuple[str, float] | None = None  # the repeating grasp demo's gripper, lift
        self._done_at: float | None = None
        self.capture = Capture(self.out_dir)
        self.session = Session(sim, notify=self.message, on_step=self._record_frame)
        self.server = viser.ViserServer(host=host, port=port, verbose=verbose)
        try:
            self.server.scene.set_up_direction("+z")
            if lite:  # software WebGL (no GPU) stalls for many seconds on these
                self.server.scene.configure_environment_map(hdri=None)
                self.server.scene.configure_default_lights(enabled=True, cast_shadow=False)
                self.server.scene.add_light_hemisphere("/sky", intensity=1.0)
            self.panel = Panel(self.server.gui, self.config)
            self.sync = self._show(sim, None)
            self.actions = self._panel_actions()
            self.panel.connect(self.press)
            self.server.scene.on_click()(self._on_click)
            self._installed(sim)
        except BaseException:
            self.server.stop()
            raise

    # -- what the loop owns ------------------------------------------------------------------
    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    @property
    def sim(self) -> Simulation:
        return self.session.sim

    @property
    def grasp(self) -> GraspRun | None:
        return self.session.grasp

    @property
    def grasp_result(self) -> dict[str, Any] | None:
        return self.session.grasp_result

    @property
    def chart(self) -> Chart:
        return self.session.chart

    # -- actions -------------------------------------------------------------------------------
    def _panel_actions(self) -> dict[str, Callable[[], Any]]:
        """What each panel widget asks for, reading the panel when the loop runs it."""
        p = self.panel
        return {
            "pause": lambda: self.set_paused(p.pause.value),
            "step": self.step_once,
            "reset": lambda: self.rebuild(self.config),
            "rebuild": lambda: self.rebuild(p.read(self.config)),
            "drop": lambda: self.drop_cube(p.cube_mass.value, p.cube_edge.value),
            "pin": lambda: self.pin(p.node.value, True),
            "unpin": lambda: self.pin(p.node.value, False),
            "drag": lambda: self.set_dragging(p.drag.value),
            "grasp": lambda: self.start_grasp(p.gripper.value, p.lift.value),
            "show": lambda: self.sync.set_visibility(p.show()),
            # The panel's names are file names only: it may be a remote user's.
            "screenshot": lambda: self.screenshot(p.shot_path.value, name_only=True),
            "record": lambda: self.set_recording(p.record.value, name_only=True),
        }

    def request(self, name: str, fn: Callable[[], Any]) -> None:
        """Queue an action for the loop (thread-safe)."""
        self.session.request(name, fn)

    def press(self, name: str) -> None:
        """Queue the panel action ``name``, as its widget does (thread-safe)."""
        self.request(name, self.actions[name])

    def _on_click(self, event: Any) -> None:
        origin, direction = np.array(event.ray_origin), np.array(event.ray_direction)
        self.request("pick", lambda: self.pick(origin, direction))

    def _on_gizmo(self, position: np.ndarray) -> None:
        self.request("drag", lambda: self.drag_to(position))

    def message(self, text: str) -> None:
        self.messages.append(text)
        self.panel.message.content = text

    def rebuild(self, config: ViewerConfig) -> None:
        """Build ``config`` and show it; on a bad value nothing changes (the old simulation
        runs on) and the error is raised."""
        sim = build_simulation(config)
        self._install(sim)
        self.config = config
        self._installed(sim)

    def _installed(self, sim: Simulation) -> None:
        top = sim.scene.topology
        text = f"built {top.n_nodes} nodes, {top.n_links} links ({sim.engine})"
        if not isinstance(sim, RuntimeEdits):
            text += f": engine {sim.engine!r} has no run-time edits (drop, pin, drag)"
        self.message(text)

    def _install(self, sim: Simulation, grasp: GraspRun | None = None) -> None:
        if grasp is None:  # a rebuild or a reset ends a repeating grasp demo
            self._repeat = None
        with self.session.lock:
            self.session.install(sim, grasp)
            self.selected, self.dragging = None, False
            self.panel.drag.value = False
            self.capture.new_simulation(sim.time)
            with self.server.atomic():
                self.sync.remove()
                self.sync = self._show(sim, grasp)

    def _show(self, sim: Simulation, grasp: GraspRun | None) -> SceneSync:
        """The browser's scene of ``sim``; the panel offers only what its engine can do."""
        self.panel.allow_edits(isinstance(sim, RuntimeEdits))
        return SceneSync(self.server, sim, grasp, self.panel.show(), self._on_gizmo)

    def _edits(self, what: str) -> RuntimeEdits:
        """The simulation's run-time edits, or an error saying the engine has none."""
        sim = self.sim
        if not isinstance(sim, RuntimeEdits):
            raise UnsupportedSceneError(
                f"engine {sim.engine!r} has no run-time edits: cannot {what}"
            )
        return sim

    def set_paused(self, paused: bool) -> None:
        self.session.set_paused(paused)
        if self.panel.pause.value != self.session.paused:
            self.panel.pause.value = self.session.paused

    def step_once(self) -> None:
        self.set_paused(True)
        self.advance(1)

    def drop_cube(self, mass: float, edge: float) -> int:
        """Drop a cube above the mesh (and the objects); its object index."""
        sim = self._edits("drop a cube")
        box = Box(edge=float(edge), mass=float(mass))  # validates: a bad value is refused
        with self.session.lock:
            i = sim.add_object(box)
            self.sync.add_object(i, self.panel.show().objects)
        self.message(f"dropped cube {i}: {mass:g} kg, edge {edge:g} m")
        return i

    def _node(self, value: float) -> int:
        return node_index(value, self.sim.scene.topology.n_nodes)

    def pin(self, node: float, pinned: bool) -> None:
        sim = self._edits("pin nodes")
        n = self._node(node)
        with self.session.lock:
            sim.set_node_pinned(n, pinned)
        self.selected = n
        self.message(f"node {n} {'pinned' if pinned else 'released'}")

    def pick(self, origin: np.ndarray, direction: np.ndarray) -> int | None:
        """Select the node nearest the clicked ray (within two spacings)."""
        d = direction / np.linalg.norm(direction)
        p = self.sim.state().node_positions - origin
        along = p @ d
        dist = np.linalg.norm(p - along[:, None] * d, axis=1)
        dist[along < 0] = np.inf
        i = int(np.argmin(dist))
        if not dist[i] < 2 * self.sim.scene.topology.spacing:
            return None
        self.selected = i
        self.panel.node.value = i
        if self.dragging:
            self.sync.show_gizmo(self.sim.state().node_positions[i])
        self.message(f"selected node {i}")
        return i

    def set_dragging(self, on: bool) -> None:
        """Drag the selected node with a gizmo: pinned while dragged, then as it was."""
        if on:
            sim = self._edits("drag nodes")
            n = self._node(self.panel.node.value)
            with self.session.lock:
                self._drag_was_pinned = bool(sim.state().node_pinned[n])
                sim.set_node_pinned(n, True)
            self.selected, self.dragging = n, True
            self.sync.show_gizmo(sim.state().node_positions[n])
        elif self.dragging:
            self.dragging = False
            self.sync.hide_gizmo()
            sim = self._edits("drag nodes")
            if self.selected is not None and not self._drag_was_pinned:
                with self.session.lock:
                    sim.set_node_pinned(self.selected, False)

    def drag_to(self, position: np.ndarray) -> None:
        if self.dragging and self.selected is not None:
            sim = self._edits("drag nodes")
            with self.session.lock:
                sim.move_pinned_node(self.selected, position)

    def start_grasp(self, gripper: str, lift: float, repeat: bool = False) -> None:
        """Switch to the grasp demo: a free cloth on the ground, the scripted sequence, on the
        configured engine (which must have kinematic bodies). ``repeat``: begin it again,
        on a fresh cloth, REPEAT_PAUSE s after each end (``view --grasp``: the sequence
        takes 5.4 s, and ended before a browser had even loaded the page)."""
        self._repeat = (gripper, float(lift)) if repeat else None
        self._done_at = None
        spec = preset(gripper)
        check_positive("lift", lift)
        if lift > MAX_LIFT:
            raise ParameterError("lift", lift, f"must be at most {MAX_LIFT} m for the demo cloth")
        # What the engine needs to hold the cloth (GRASP_OPTIONS: PhysX's TGS, for a grip
        # force) under what the user set.
        options = grasp_options(self.config.engine, self.config.options)
        run = grasp_demo(spec, float(lift), engine=self.config.engine, options=options)
        self._install(run.sim, run)
        self.message(f"grasp with {spec.name}: lift {lift:g} m")

    # -- capture ------------------------------------------------------------------------------
    def frame(self, width: int = 640, height: int = 480) -> np.ndarray:
        """The current state rendered offscreen (no browser): (H, W, 3) uint8."""
        return self.capture.frame(self.sim, self.grasp, self.panel.show(), width, height)

    def screenshot(self, path: str | Path, name_only: bool = False) -> Path:
        with self.session.lock:
            out = self.capture.screenshot(path, self.frame(), name_only)
        self.message(f"screenshot: {out}")
        return out

    def set_recording(
        self, on: bool, path: str | Path | None = None, name_only: bool = False
    ) -> None:
        """Start (to ``path``, default the panel's MP4 name) or stop recording."""
        if on and self.capture.recording is None:
            if path is not None:
                self.panel.rec_path.value = str(path)
            pads = self.grasp.spec.pad_half_size if self.grasp is not None else None
            rec = self.capture.start(
                self.panel.rec_path.value, self.sim.time, name_only, self.sim, pads, self.grasp
            )
            self.message(f"recording to {rec.path}")
        elif not on and self.capture.recording is not None:
            rec = self.capture.stop()
            assert rec is not None
            self.message(f"recorded {rec.frames} frames to {rec.path}")

    def _record_frame(self) -> None:
        rec = self.capture.recording
        if rec is not None:
            rec.offer(self.sim.time, self.frame)

    # -- the loop ------------------------------------------------------------------------------
    def advance(self, n: int = 1) -> None:
        """``n`` steps of the simulation (driven by the grasp script while one runs)."""
        self.session.advance(n)

    def tick(self, max_wall: float = 1 / 30) -> int:
        """One loop iteration: actions, the steps that real time asks for (at most
        ``max_wall`` seconds of stepping), a scene update. Returns the steps taken."""
        s = self.session
        acted = s.run_actions()
        steps = s.step_realtime(max_wall)
        if s.paused and not self.panel.pause.value:  # paused by a blow-up
            self.panel.pause.value = True
        # Send only what changed: a paused viewer sends nothing (browsers on software WebGL
        # fall behind a stream of identical updates).
        if steps or acted:
            self.sync.update(self.sim.state())
        self._maybe_repeat()
        if acted or (steps and time.perf_counter() - self._panel_sent > PANEL_PERIOD):
            self._update_panel()
        return steps

    def _maybe_repeat(self) -> None:
        """The repeating grasp demo: begin again REPEAT_PAUSE wall seconds after an end."""
        grasp = self.session.grasp
        if self._repeat is None or grasp is None or not grasp.done:
            return
        now = time.perf_counter()
        if self._done_at is None:
            self._done_at = now
        elif now - self._done_at >= REPEAT_PAUSE:
            self.start_grasp(*self._repeat, repeat=True)

    def _update_panel(self) -> None:
        """Status line and chart: a few times a second (each update re-renders the panel)."""
        self._panel_sent = time.perf_counter()
        s, sim = self.session, self.sim
        running = "paused" if s.paused else f"real-time factor **{s.rtf:.2f}**"
        phase = f" · grasp: {s.grasp.phase_name}" if s.grasp is not None else ""
        self.panel.status.content = (
            f"t = {sim.time:.2f} s · {sim.scene.topology.n_nodes} nodes · dt {sim.scene.dt:g} s"
            f" · {sim.engine} · {running}{phase}"
        )
        if s.chart.t:
            self.panel.chart.data = s.chart.arrays()

    def run(
        self, duration: float | None = None, steps: int | None = None, fps: float = 30.0
    ) -> dict[str, float]:
        """Serve until stop(), ``duration`` wall seconds, or ``steps`` simulated steps.
        Returns simulated and wall time (a rebuild restarts the simulated clock)."""
        try:
            return self.session.run(self.tick, duration, steps, fps)
        finally:
            self.set_recording(False)

    def start(self, **run_options: Any) -> None:
        self.session.start(lambda: self.run(**run_options))

    def stop(self) -> None:
        self.session.stop()
        self.server.stop()
