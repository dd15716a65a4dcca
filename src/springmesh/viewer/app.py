"""The live viewer: a viser server showing a running simulation, with a runtime panel.

One loop thread owns the simulation. GUI callbacks (viser's threads) never touch it: they
queue actions, which the loop runs between steps; a bad value or a failing action becomes a
message in the panel and the loop carries on.
"""

from __future__ import annotations

import collections
import dataclasses
import io as _io
import math
import queue
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from springmesh import measure
from springmesh import topology as tp
from springmesh.engines import check_state
from springmesh.errors import ParameterError, SpringmeshError, check_choice, check_positive
from springmesh.gripper import PRESETS, GraspRun, cloth_scene, preset
from springmesh.material import FIXED, JOINTS, Material
from springmesh.scene import Box, Scene
from springmesh.viewer.render import FrameData, Renderer, VideoWriter, mesh_colors, write_png

KINDS = ("grid", "beehive", "multilayer")
PAD_COLOR = (0.35, 0.35, 0.40)
PALM_COLOR = (0.20, 0.20, 0.24)
OBJECT_COLOR = (0.30, 0.45, 0.85)
PANEL_PERIOD = 0.5  # [s] between status and chart updates


@dataclasses.dataclass(frozen=True)
class ViewerConfig:
    """Everything the panel's "Rebuild" applies. Checked by building it (see :meth:`scene`)."""

    kind: str = "grid"
    cells: tuple[int, int] = (20, 20)
    size: tuple[float, float] | None = (20.0, 20.0)
    spacing: float | None = None
    layers: int = 2
    k: float = 10.0
    c: float = 1.0
    diagonal_factor: float = tp.lattice.SQRT2
    joint: str = "configurable"
    angular_stiffness: float | None = None  # None: k r^2
    node_mass: float = 0.01
    collider_radius: float | None = None  # None: the spacing
    friction: float = 0.6
    bounciness: float = 0.0
    node_gravity: bool = False
    fixed: str = "perimeter"
    cube_mass: float = 10.0  # a cube dropped at start; 0 for none
    cube_edge: float = 4.0
    profile: str = "unity"

    def scene(self) -> Scene:
        """The scene this configuration describes; raises ParameterError on a bad value."""
        check_choice("topology", self.kind, KINDS)
        if self.kind == "grid":
            top = tp.grid(self.cells, self.size, self.spacing, 8, self.diagonal_factor)
        elif self.kind == "beehive":
            top = tp.beehive(self.cells, self.size, self.spacing)
        else:
            top = tp.multilayer(
                self.cells, self.size, self.spacing, self.layers,
                diagonal_factor=self.diagonal_factor,
            )  # fmt: skip
        mat = Material(
            k=self.k, c=self.c, diagonal_factor=self.diagonal_factor, joint=self.joint,
            angular_stiffness=self.angular_stiffness, node_mass=self.node_mass,
            collider_radius=self.collider_radius, friction=self.friction,
            bounciness=self.bounciness, node_gravity=self.node_gravity, fixed=self.fixed,
        )  # fmt: skip
        check_positive("cube_mass", self.cube_mass, allow_zero=True)
        objects = (Box(edge=self.cube_edge, mass=self.cube_mass),) if self.cube_mass > 0 else ()
        return Scene(top, mat, objects)


def _optional_float(name: str, text: str) -> float | None:
    """A typed optional number: blank or "auto" is None."""
    s = str(text).strip()
    if s.lower() in ("", "auto", "none"):
        return None
    try:
        return float(s)
    except ValueError:
        raise ParameterError(name, text, "must be a number, or blank for the default") from None


def _pair(name: str, text: str) -> tuple[float, float] | None:
    s = str(text).replace(",", " ").split()
    if not s or s[0].lower() in ("auto", "none"):
        return None
    try:
        a, b = (float(v) for v in s)
    except ValueError:
        raise ParameterError(name, text, "must be two numbers 'B H', or blank") from None
    return a, b


def _cells(value: tuple[float, float]) -> tuple[int, int]:
    out = []
    for v in value:
        if not (math.isfinite(v) and float(v).is_integer() and v >= 1):
            raise ParameterError("cells", tuple(value), "must be two integers >= 1")
        out.append(int(v))
    return out[0], out[1]


def _surface(top: tp.Topology, pos: np.ndarray) -> Any:
    """Every layer's surface with height colours (flat sheets stay one colour, see
    render.mesh_colors), as a trimesh for viser's GLB."""
    import trimesh

    rgba = np.full((len(pos), 4), 255, np.uint8)
    rgba[:, :3] = np.round(255 * mesh_colors(pos[:, 2]))
    return trimesh.Trimesh(pos, top.triangles, vertex_colors=rgba, process=False)


class Chart:
    """Ring buffers of the live chart: time, D_mean, load contact force."""

    def __init__(self, length: int = 600) -> None:
        self.t: collections.deque[float] = collections.deque(maxlen=length)
        self.d_mean: collections.deque[float] = collections.deque(maxlen=length)
        self.force: collections.deque[float] = collections.deque(maxlen=length)

    def add(self, t: float, d: float, f: float) -> None:
        self.t.append(t)
        self.d_mean.append(d)
        self.force.append(f)

    def clear(self) -> None:
        for q in (self.t, self.d_mean, self.force):
            q.clear()

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.array(self.t), np.array(self.d_mean), np.array(self.force)


class ViewerApp:
    """A simulation served live to the browser. Create, then :meth:`run` (blocking) or
    :meth:`start` (a background thread) and :meth:`stop`."""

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
        self.out_dir = Path(out_dir)
        self._actions: queue.Queue[tuple[str, Callable[[], Any]]] = queue.Queue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.lock = threading.RLock()  # held while the loop touches the sim or the scene
        self.messages: collections.deque[str] = collections.deque(maxlen=200)  # newest last
        self.paused = False
        self.chart = Chart()
        self.grasp: GraspRun | None = None
        self.grasp_result: dict[str, Any] | None = None
        self.selected: int | None = None
        self.dragging = False
        self.recorder: VideoWriter | None = None
        self.rtf = 0.0
        self.frames_sent = 0
        self._panel_sent = 0.0
        self._renderer: Renderer | None = None
        self._sim: Any = None

        self.server = viser.ViserServer(host=host, port=port, verbose=verbose)
        self.server.scene.set_up_direction("+z")
        if lite:  # software WebGL (no GPU) stalls for many seconds on these
            self.server.scene.configure_environment_map(hdri=None)
            self.server.scene.configure_default_lights(enabled=True, cast_shadow=False)
            self.server.scene.add_light_hemisphere("/sky", intensity=1.0)
        try:
            self._build_gui()
            self._rebuild(self.config)  # a bad initial config raises: the caller's error
        except BaseException:
            self.server.stop()
            raise

    # -- properties --------------------------------------------------------------------------
    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    @property
    def sim(self) -> Any:
        return self._sim

    # -- GUI ---------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        c = self.config
        self.g_status = gui.add_markdown("starting")
        self.g_message = gui.add_markdown("")
        with gui.add_folder("Run"):
            self.g_pause = gui.add_checkbox("Pause", False)
            self.g_step = gui.add_button("Step")
            self.g_reset = gui.add_button("Reset")
        with gui.add_folder("Material"):
            self.g_kind = gui.add_dropdown("Topology", KINDS, initial_value=c.kind)
            self.g_cells = gui.add_vector2("Cells", c.cells, step=1)
            self.g_size = gui.add_text("Size B H [m]", " ".join(f"{v:g}" for v in c.size or ()))
            self.g_spacing = gui.add_text(
                "Spacing [m]", "" if c.spacing is None else f"{c.spacing:g}"
            )
            self.g_layers = gui.add_number("Layers", c.layers, step=1)
            self.g_k = gui.add_number("k [N/m]", c.k)
            self.g_c = gui.add_number("c [N s/m]", c.c)
            self.g_diag = gui.add_number("Diagonal factor", c.diagonal_factor)
            self.g_joint = gui.add_dropdown("Joint", JOINTS, initial_value=c.joint)
            self.g_ang = gui.add_text(
                "Angular stiffness", "" if c.angular_stiffness is None else str(c.angular_stiffness)
            )
            self.g_mass = gui.add_number("Node mass [kg]", c.node_mass)
            self.g_radius = gui.add_text(
                "Collider radius [m]", "" if c.collider_radius is None else str(c.collider_radius)
            )
            self.g_friction = gui.add_number("Friction", c.friction)
            self.g_bounce = gui.add_number("Bounciness", c.bounciness)
            self.g_gravity = gui.add_checkbox("Gravity on nodes", c.node_gravity)
            self.g_fixed = gui.add_dropdown("Fixed", FIXED, initial_value=c.fixed)
            self.g_rebuild = gui.add_button("Rebuild")
        with gui.add_folder("Load"):
            self.g_cube_mass = gui.add_number("Cube mass [kg]", c.cube_mass or 10.0)
            self.g_cube_edge = gui.add_number("Cube edge [m]", c.cube_edge)
            self.g_drop = gui.add_button("Drop cube")
        with gui.add_folder("Nodes"):
            self.g_node = gui.add_number("Node", 0, step=1, hint="or click a node in the scene")
            self.g_pin = gui.add_button("Pin")
            self.g_unpin = gui.add_button("Unpin")
            self.g_drag = gui.add_checkbox("Drag (gizmo)", False)
        with gui.add_folder("Gripper"):
            self.g_gripper = gui.add_dropdown("Gripper", tuple(PRESETS))
            self.g_lift = gui.add_number("Lift [m]", 0.10)
            self.g_grasp = gui.add_button("Run grasp")
        with gui.add_folder("Show"):
            self.g_show_mesh = gui.add_checkbox("Surface", True)
            self.g_show_nodes = gui.add_checkbox("Node spheres", False)
            self.g_show_links = gui.add_checkbox("Links", False)
            self.g_show_objects = gui.add_checkbox("Objects and grippers", True)
        with gui.add_folder("Chart"):
            import viser.uplot as up

            empty = np.zeros(1)
            self.g_chart = gui.add_uplot(
                (empty, empty, empty),
                series=(
                    up.Series(label="t [s]"),
                    up.Series(label="D_mean [m]", stroke="#1f77b4", width=2, scale="m"),
                    up.Series(label="load force [N]", stroke="#d62728", width=2, scale="N"),
                ),
                scales={"x": up.Scale(time=False), "m": up.Scale(), "N": up.Scale()},
                axes=(up.Axis(), up.Axis(scale="m"), up.Axis(scale="N", side=1)),
                aspect=1.6,
            )
        with gui.add_folder("Capture"):
            self.g_shot_path = gui.add_text("PNG", "springmesh-view.png")
            self.g_shot = gui.add_button("Screenshot")
            self.g_rec_path = gui.add_text("MP4", "springmesh-view.mp4")
            self.g_record = gui.add_checkbox("Record", False)

        q = self.request
        self.g_pause.on_update(lambda _: q("pause", lambda: self._set_paused(self.g_pause.value)))
        self.g_step.on_click(lambda _: q("step", self._step_once))
        self.g_reset.on_click(lambda _: q("reset", lambda: self._rebuild(self.config)))
        self.g_rebuild.on_click(lambda _: q("rebuild", self._rebuild_from_panel))
        self.g_drop.on_click(
            lambda _: q(
                "drop", lambda: self.drop_cube(self.g_cube_mass.value, self.g_cube_edge.value)
            )
        )
        self.g_pin.on_click(lambda _: q("pin", lambda: self.pin(self.g_node.value, True)))
        self.g_unpin.on_click(lambda _: q("unpin", lambda: self.pin(self.g_node.value, False)))
        self.g_drag.on_update(lambda _: q("drag", lambda: self.set_dragging(self.g_drag.value)))
        self.g_grasp.on_click(
            lambda _: q("grasp", lambda: self.start_grasp(self.g_gripper.value, self.g_lift.value))
        )
        for h in (self.g_show_mesh, self.g_show_nodes, self.g_show_links, self.g_show_objects):
            h.on_update(lambda _: q("show", self._redraw_visibility))
        self.g_shot.on_click(
            lambda _: q("screenshot", lambda: self.screenshot(self.g_shot_path.value))
        )
        self.g_record.on_update(
            lambda _: q("record", lambda: self.set_recording(self.g_record.value))
        )

        @self.server.scene.on_click()
        def _(event: Any) -> None:
            origin, direction = np.array(event.ray_origin), np.array(event.ray_direction)
            q("pick", lambda: self.pick(origin, direction))

    def request(self, name: str, fn: Callable[[], Any]) -> None:
        """Queue an action for the loop (thread-safe; what GUI callbacks do)."""
        self._actions.put((name, fn))

    def message(self, text: str) -> None:
        self.messages.append(text)
        self.g_message.content = text

    def _run_actions(self) -> int:
        done = 0
        while True:
            try:
                name, fn = self._actions.get_nowait()
            except queue.Empty:
                return done
            done += 1
            try:
                fn()
            except SpringmeshError as e:
                self.message(f"**{name} refused:** {e}")
            except Exception as e:  # the loop must survive anything a user can click
                self.message(f"**{name} failed:** {type(e).__name__}: {e}")

    # -- actions (run on the loop thread) ----------------------------------------------------
    def panel_config(self) -> ViewerConfig:
        """The configuration typed into the panel; raises ParameterError on a bad value."""
        g = self
        layers = g.g_layers.value
        if not float(layers).is_integer():
            raise ParameterError("layers", layers, "must be an integer >= 1")
        return dataclasses.replace(
            self.config,
            kind=g.g_kind.value, cells=_cells(g.g_cells.value),
            size=_pair("size", g.g_size.value),
            spacing=_optional_float("spacing", g.g_spacing.value),
            layers=int(layers), k=float(g.g_k.value), c=float(g.g_c.value),
            diagonal_factor=float(g.g_diag.value), joint=g.g_joint.value,
            angular_stiffness=_optional_float("angular_stiffness", g.g_ang.value),
            node_mass=float(g.g_mass.value),
            collider_radius=_optional_float("collider_radius", g.g_radius.value),
            friction=float(g.g_friction.value), bounciness=float(g.g_bounce.value),
            node_gravity=bool(g.g_gravity.value), fixed=g.g_fixed.value,
        )  # fmt: skip

    def _rebuild_from_panel(self) -> None:
        self._rebuild(self.panel_config())

    def _rebuild(self, config: ViewerConfig) -> None:
        scene = config.scene()  # raises before anything changes: the old sim keeps running
        self._install(scene, config.profile)
        self.config = config
        self.message(f"built {scene.topology.n_nodes} nodes, {scene.topology.n_links} links")

    def _install(self, scene: Scene, profile: str = "unity") -> None:
        from springmesh.engines.physx import PhysxSimulation

        with self.lock:
            sim = PhysxSimulation(scene, profile=profile)
            self._sim = sim
            self.grasp = None
            self.selected = None
            self.dragging = False
            self.chart.clear()
            self._renderer = None
            self._rest = scene.topology.positions.copy()
            self._anchor: tuple[float, float] | None = None
            self._rtf_window: collections.deque[tuple[float, float]] = collections.deque()
            self._reset_scene_nodes()

    def _set_paused(self, paused: bool) -> None:
        self.paused = bool(paused)
        self._anchor = None

    def _step_once(self) -> None:
        self.paused = True
        self.g_pause.value = True
        self.advance(1)

    def drop_cube(self, mass: float, edge: float) -> int:
        box = Box(edge=float(edge), mass=float(mass))  # validates: a bad value is refused
        with self.lock:
            i = self._sim.add_object(box)
            self._add_object_node(i)
        self.message(f"dropped cube {i}: {mass:g} kg, edge {edge:g} m")
        return i

    def pin(self, node: float, pinned: bool) -> None:
        n = self._node_index(node)
        with self.lock:
            self._sim.set_node_pinned(n, pinned)
        self.selected = n
        self.message(f"node {n} {'pinned' if pinned else 'released'}")

    def _node_index(self, node: float) -> int:
        if not (math.isfinite(node) and float(node).is_integer()):
            raise ParameterError("node", node, "must be a node index")
        n = int(node)
        if not 0 <= n < len(self._sim.nodes):
            raise ParameterError("node", n, f"must be in 0..{len(self._sim.nodes) - 1}")
        return n

    def pick(self, origin: np.ndarray, direction: np.ndarray) -> int | None:
        """Select the node nearest the clicked ray (within a few spacings)."""
        d = direction / np.linalg.norm(direction)
        p = self._sim.node_positions() - origin
        along = p @ d
        dist = np.linalg.norm(p - along[:, None] * d, axis=1)
        dist[along < 0] = np.inf
        i = int(np.argmin(dist))
        if not dist[i] < 2 * self._sim.scene.topology.spacing:
            return None
        self.selected = i
        self.g_node.value = i
        if self.dragging:
            self._place_gizmo()
        self.message(f"selected node {i}")
        return i

    def set_dragging(self, on: bool) -> None:
        """Drag the selected node with a gizmo: pinned while dragged, released after."""
        if on:
            n = self._node_index(self.g_node.value)
            with self.lock:
                self._sim.set_node_pinned(n, True)
            self.selected, self.dragging = n, True
            self._place_gizmo()
        else:
            self.dragging = False
            self.g_gizmo.visible = False
            if self.selected is not None and not self._sim.scene.fixed[self.selected]:
                with self.lock:
                    self._sim.set_node_pinned(self.selected, False)

    def _place_gizmo(self) -> None:
        assert self.selected is not None
        self.g_gizmo.position = self._sim.node_positions()[self.selected]
        self.g_gizmo.visible = True

    def drag_to(self, position: np.ndarray) -> None:
        if self.dragging and self.selected is not None:
            with self.lock:
                self._sim.move_pinned_node(self.selected, position)

    def start_grasp(self, gripper: str, lift: float) -> None:
        """Switch to the grasp demo: a free cloth on the ground, the scripted sequence."""
        spec = preset(gripper)
        check_positive("lift", lift)
        if lift > 0.3:
            raise ParameterError("lift", lift, "must be at most 0.3 m for the demo cloth")
        self._install(cloth_scene())
        with self.lock:
            self._sim.step(30)  # let the cloth settle on the ground
            self.grasp = GraspRun(self._sim, spec, lift=float(lift))
            self.grasp_result = None
            self._reset_scene_nodes()
        self.message(f"grasp with {spec.name}: lift {lift:g} m")

    def _redraw_visibility(self) -> None:
        self.h_mesh.visible = self.g_show_mesh.value
        self.h_nodes.visible = self.g_show_nodes.value
        self.h_links.visible = self.g_show_links.value
        for h in (*self.h_objects, *self.h_pads):
            h.visible = self.g_show_objects.value

    # -- capture ------------------------------------------------------------------------------
    def frame(self, width: int = 640, height: int = 480) -> np.ndarray:
        """The current state rendered offscreen (no browser): (H, W, 3) uint8."""
        sim = self._sim
        if self._renderer is None or (self._renderer.width, self._renderer.height) != (
            width,
            height,
        ):
            self._renderer = Renderer(width, height)
            pts = [sim.node_positions(), self._rest]
            if self.grasp is not None:
                pts.append(self.grasp.target + [0, 0, self.grasp.lift + 0.1])
            self._renderer.fit(np.vstack(pts))
        centres, quats, halves, colors = self._boxes()
        ground = sim.scene.ground.height if sim.scene.ground is not None else None
        return self._renderer.render(
            FrameData(
                sim.node_positions(), sim.scene.topology.triangles,
                links=sim.scene.topology.links if self.g_show_links.value else None,
                show_nodes=self.g_show_nodes.value, box_centres=centres, box_quats=quats,
                box_halves=halves, box_colors=colors, ground=ground,
                caption=f"t = {sim.time:6.2f} s",
            )
        )  # fmt: skip

    def screenshot(self, path: str | Path) -> Path:
        p = Path(path)
        p = p if p.is_absolute() else self.out_dir / p
        with self.lock:
            out = write_png(p, self.frame())
        self.message(f"screenshot: {out}")
        return out

    def set_recording(self, on: bool) -> None:
        if on and self.recorder is None:
            p = Path(self.g_rec_path.value)
            self.recorder = VideoWriter(p if p.is_absolute() else self.out_dir / p, fps=25)
            self._next_frame_t = self._sim.time
            self.message(f"recording to {self.recorder.path}")
        elif not on and self.recorder is not None:
            rec, self.recorder = self.recorder, None
            out = rec.close()
            self.message(f"recorded {rec.frames} frames to {out}")

    # -- scene nodes (viser) -------------------------------------------------------------------
    def _boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        sim = self._sim
        poses = sim.object_poses()
        halves = [
            o.half_size if isinstance(o, Box) else np.full(3, o.radius) for o in sim.scene.objects
        ]
        centres, quats = [poses[:, :3]], [poses[:, 3:]]
        halves_l = [np.reshape(halves, (-1, 3))]
        colors = [np.tile(OBJECT_COLOR, (len(poses), 1))]
        if self.grasp is not None:
            c, q, h = self.grasp.gripper.boxes()
            centres.append(c)
            quats.append(q)
            halves_l.append(h)
            colors.append(np.array([PAD_COLOR, PAD_COLOR, PALM_COLOR]))
        return tuple(np.concatenate(a) for a in (centres, quats, halves_l, colors))  # type: ignore[return-value]

    def _reset_scene_nodes(self) -> None:
        scene = self.server.scene
        sim = self._sim
        top = sim.scene.topology
        pos = sim.node_positions()
        with self.server.atomic():
            for name in ("/mesh", "/nodes", "/links", "/objects", "/gripper", "/ground", "/drag"):
                h = scene.get_handle_by_name(name)
                if h is not None:
                    h.remove()
            self.h_mesh = scene.add_mesh_trimesh("/mesh", _surface(top, pos))
            r = sim.scene.material.radius(top)
            self.h_nodes = scene.add_point_cloud(
                "/nodes", pos.astype(np.float32), colors=(40, 40, 50),
                point_size=min(r, top.spacing), point_shape="circle",
                visible=self.g_show_nodes.value,
            )  # fmt: skip
            self.h_links = scene.add_line_segments(
                "/links", pos[top.links].astype(np.float32), colors=(30, 30, 40),
                thickness=2.0, thickness_units="screen", visible=self.g_show_links.value,
            )  # fmt: skip
            self.h_objects = []
            for i in range(len(sim.objects)):
                self._add_object_node(i)
            self.h_pads = []
            if self.grasp is not None:
                _, _, halves = self.grasp.gripper.boxes()
                for i, h in enumerate(halves):
                    color = PALM_COLOR if i == 2 else PAD_COLOR
                    self.h_pads.append(
                        scene.add_box(
                            f"/gripper/part_{i}",
                            color=tuple(int(255 * v) for v in color),
                            dimensions=tuple(2 * h),
                        )  # fmt: skip
                    )
            if sim.scene.ground is not None:
                ext = float(np.ptp(top.positions[:, :2], axis=0).max()) * 3
                scene.add_grid(
                    "/ground", ext, ext, cell_size=ext / 20, section_size=ext / 4,
                    position=(0.0, 0.0, sim.scene.ground.height), plane_opacity=0.3,
                )  # fmt: skip
            self.g_gizmo = scene.add_transform_controls(
                "/drag", scale=max(top.spacing * 3, 0.1), disable_rotations=True, visible=False
            )
            self.g_gizmo.on_update(
                lambda _: self.request(
                    "drag", lambda: self.drag_to(np.array(self.g_gizmo.position))
                )
            )
            self._redraw_visibility()
            self._update_scene_nodes()
        self._aim_cameras(pos)

    def _aim_cameras(self, pos: np.ndarray) -> None:
        """Look at the mesh from a three-quarter view (new clients and connected ones)."""
        lo, hi = pos.min(axis=0), pos.max(axis=0)
        if self.grasp is not None:
            hi = np.maximum(hi, self.grasp.target + [0, 0, self.grasp.lift + 0.1])
        centre = (lo + hi) / 2
        eye = centre + max(float(np.max(hi - lo)), 0.1) * np.array([0.9, -1.1, 0.8])
        self.server.initial_camera.position = eye
        self.server.initial_camera.look_at = centre
        for client in self.server.get_clients().values():
            client.camera.position = eye
            client.camera.look_at = centre

    def _add_object_node(self, i: int) -> None:
        o = self._sim.scene.objects[i]
        dims = tuple(2 * o.half_size) if isinstance(o, Box) else (2 * o.radius,) * 3
        h = self.server.scene.add_box(
            f"/objects/{i}", color=tuple(int(255 * v) for v in OBJECT_COLOR), dimensions=dims,
            visible=self.g_show_objects.value,
        )  # fmt: skip
        self.h_objects.append(h)

    def _update_scene_nodes(self) -> None:
        sim = self._sim
        top = sim.scene.topology
        pos = sim.node_positions()
        with self.server.atomic():
            if self.h_mesh.visible:
                buf = _io.BytesIO()
                _surface(top, pos).export(buf, file_type="glb")
                self.h_mesh.glb_data = buf.getvalue()
            if self.h_nodes.visible:
                self.h_nodes.points = pos.astype(np.float32)
                self.h_nodes.colors = (255 * mesh_colors(pos[:, 2])).astype(np.uint8)
            if self.h_links.visible:
                self.h_links.points = pos[top.links].astype(np.float32)
            poses = sim.object_poses()
            for h, pose in zip(self.h_objects, poses, strict=True):
                h.position, h.wxyz = pose[:3], pose[3:]
            if self.grasp is not None:
                c, q, _ = self.grasp.gripper.boxes()
                for h, ci, qi in zip(self.h_pads, c, q, strict=True):
                    h.position, h.wxyz = ci, qi
        self.frames_sent += 1

    # -- the loop ------------------------------------------------------------------------------
    def advance(self, n: int = 1) -> None:
        """``n`` steps of the simulation (driven by the grasp script while one runs)."""
        sim = self._sim
        with self.lock:
            for _ in range(n):
                if self.grasp is not None and not self.grasp.done:
                    self.grasp.step()
                    if self.grasp.done and self.grasp_result is None:
                        self.grasp_result = self.grasp.result().to_dict()
                        r = self.grasp_result
                        self.message(
                            f"grasp done: lift {r['lift_achieved']:.3f} of "
                            f"{r['lift_commanded']:.3f} m, slip {r['slip'] * 1000:.1f} mm, "
                            f"peak force {r['peak_contact_force']:.2f} N"
                        )
                else:
                    sim.step(1)
                self._sample()
                if self.recorder is not None and sim.time >= self._next_frame_t - 1e-9:
                    self.recorder.add(self.frame())
                    self._next_frame_t += 1 / 25
        check_state(sim)

    def _sample(self) -> None:
        sim = self._sim
        if sim.time < (self.chart.t[-1] if self.chart.t else -1) + 0.05 - 1e-9:
            return
        fixed = sim.node_pinned()
        d = measure.d_mean(self._rest, sim.node_positions(), fixed)
        if self.grasp is not None:
            f = float(self.grasp.last_forces.max(initial=0.0))
        else:
            f = float(sim.contact_forces()[:, 2].sum()) if sim.objects else 0.0
        self.chart.add(sim.time, d, f)

    def tick(self, max_wall: float = 1 / 30) -> int:
        """One loop iteration: actions, the steps that real time asks for (at most
        ``max_wall`` seconds of stepping), a scene update. Returns the steps taken."""
        acted = self._run_actions()
        sim = self._sim
        dt = sim.scene.dt
        now = time.perf_counter()
        steps = 0
        if not self.paused:
            if self._anchor is None:
                self._anchor = (now, sim.time)
            due = int((now - self._anchor[0]) / dt - (sim.time - self._anchor[1]) / dt + 1e-9)
            t0 = time.perf_counter()
            try:
                while steps < due and time.perf_counter() - t0 < max_wall:
                    self.advance(1)
                    steps += 1
            except SpringmeshError as e:
                self._set_paused(True)
                self.g_pause.value = True
                self.message(f"**paused:** {e}")
            if steps < due:  # slower than real time: do not build up a backlog
                self._anchor = (time.perf_counter(), sim.time)
            self._rtf_window.append((time.perf_counter(), sim.time))
            while (
                len(self._rtf_window) > 2 and self._rtf_window[-1][0] - self._rtf_window[0][0] > 1
            ):
                self._rtf_window.popleft()
            (w0, s0), (w1, s1) = self._rtf_window[0], self._rtf_window[-1]
            self.rtf = (s1 - s0) / (w1 - w0) if w1 > w0 else 0.0
        # Send only what changed: a paused viewer sends nothing (browsers on software WebGL
        # fall behind a stream of identical updates).
        if steps or acted:
            self._update_scene_nodes()
        if acted or (steps and time.perf_counter() - self._panel_sent > PANEL_PERIOD):
            self._update_panel()
        return steps

    def _update_panel(self) -> None:
        """Status line and chart: a few times a second (each update re-renders the panel)."""
        self._panel_sent = time.perf_counter()
        sim = self._sim
        top = sim.scene.topology
        state = "paused" if self.paused else f"real-time factor **{self.rtf:.2f}**"
        phase = f" · grasp: {self.grasp.phase_name}" if self.grasp is not None else ""
        self.g_status.content = (
            f"t = {sim.time:.2f} s · {top.n_nodes} nodes · dt {sim.scene.dt:g} s · {state}{phase}"
        )
        if self.chart.t:
            self.g_chart.data = self.chart.arrays()

    def run(
        self, duration: float | None = None, steps: int | None = None, fps: float = 30.0
    ) -> dict[str, float]:
        """Serve until stop(), ``duration`` wall seconds, or ``steps`` simulated steps.
        Returns simulated and wall time (a rebuild restarts the simulated clock)."""
        w0 = time.perf_counter()
        t_end = None if duration is None else w0 + duration
        start = round(self._sim.time / self._sim.scene.dt)
        sim_t0, sim0 = self._sim.time, self._sim
        try:
            while not self._stop.is_set():
                t0 = time.perf_counter()
                self.tick(max_wall=0.8 / fps)
                if t_end is not None and time.perf_counter() >= t_end:
                    break
                if (
                    steps is not None
                    and round(self._sim.time / self._sim.scene.dt) - start >= steps
                ):
                    break
                self._stop.wait(max(0.0, 1 / fps - (time.perf_counter() - t0)))
        finally:
            if self.recorder is not None:
                self.set_recording(False)
        wall = time.perf_counter() - w0
        simulated = self._sim.time - (sim_t0 if self._sim is sim0 else 0.0)
        return {"sim_time": simulated, "wall_time": wall, "real_time_factor": simulated / wall}

    def start(self, **run_options: Any) -> None:
        self._thread = threading.Thread(target=self.run, kwargs=run_options, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
        self.server.stop()
