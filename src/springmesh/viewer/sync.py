"""The browser's 3D scene of one simulation: viser nodes for the surface, the node spheres, the
links, the objects, the gripper, the ground and the drag gizmo. Made for a simulation, moved
to its state each frame, removed when the viewer builds another."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from springmesh.engines import Simulation, State, Tearing
from springmesh.gripper import GraspRun
from springmesh.io import surface_mesh
from springmesh.measure import intact_triangles
from springmesh.topology import Topology
from springmesh.viewer.config import Show
from springmesh.viewer.look import (
    GRIPPER_COLORS,
    OBJECT_COLOR,
    boxes,
    half_sizes,
    rgb8,
    view_points,
)
from springmesh.viewer.render import mesh_colors

if TYPE_CHECKING:
    import trimesh
    import viser


def surface(
    top: Topology, positions: np.ndarray, broken: np.ndarray | None = None
) -> trimesh.Trimesh:
    """io.surface_mesh with the viewer's colours: the same gradient, but never spread over
    less than 2 mm, so float noise on a flat sheet stays one colour (render.mesh_colors).
    Where links are ``broken`` the surface opens."""
    mesh = surface_mesh(
        top, positions, top.triangles[intact_triangles(top.triangles, top.links, broken)]
    )
    rgba = np.full((len(positions), 4), 255, np.uint8)
    rgba[:, :3] = rgb8(mesh_colors(positions[:, 2]))
    mesh.visual.vertex_colors = rgba
    return mesh


class SceneSync:
    """The viser scene nodes of ``sim`` (and of the gripper of ``grasp``)."""

    def __init__(
        self,
        server: viser.ViserServer,
        sim: Simulation,
        grasp: GraspRun | None,
        show: Show,
        on_drag: Callable[[np.ndarray], None],
    ) -> None:
        self.server, self.sim, self.grasp = server, sim, grasp
        scene = server.scene
        top = sim.scene.topology
        state = sim.state()
        pos = state.node_positions
        r = sim.scene.material.radius(top)
        self.mesh = scene.add_mesh_trimesh("/mesh", surface(top, pos), visible=show.mesh)
        self.nodes = scene.add_point_cloud(
            "/nodes", pos.astype(np.float32), colors=(40, 40, 50),
            point_size=min(r, top.spacing), point_shape="circle", visible=show.nodes,
        )  # fmt: skip
        self.links = scene.add_line_segments(
            "/links", pos[top.links].astype(np.float32), colors=(30, 30, 40),
            thickness=2.0, thickness_units="screen", visible=show.links,
        )  # fmt: skip
        self.objects: list[viser.BoxHandle] = []
        for i in range(len(sim.objects)):
            self.add_object(i, show.objects)
        self.pads: list[viser.BoxHandle] = []
        self.fingers: list[viser.MeshHandle] = []  # the model's own meshes, where it has them
        if grasp is not None:
            _, _, halves = grasp.gripper.boxes()
            visuals = grasp.spec.table.visuals
            self.pads = [
                scene.add_box(
                    f"/gripper/part_{i}",
                    color=tuple(rgb8(color)),
                    dimensions=tuple(2 * h),
                    # with the real fingers drawn, the pads and the palm are theirs to show
                    visible=show.objects and not visuals,
                )  # fmt: skip
                for i, (h, color) in enumerate(zip(halves, GRIPPER_COLORS, strict=True))
            ]
            self.fingers = [
                scene.add_mesh_simple(
                    f"/gripper/model/{i}_{v.name}",
                    v.vertices,
                    v.faces,
                    color=tuple(int(255 * c) for c in v.rgba[:3]),
                    visible=show.objects,
                )  # fmt: skip
                for i, v in enumerate(visuals)
            ]
        self.ground: viser.GridHandle | None = None
        if sim.scene.ground is not None:
            ext = float(np.ptp(top.positions[:, :2], axis=0).max()) * 3
            self.ground = scene.add_grid(
                "/ground", ext, ext, cell_size=ext / 20, section_size=ext / 4,
                position=(0.0, 0.0, sim.scene.ground.height), plane_opacity=0.3,
            )  # fmt: skip
        self.gizmo = scene.add_transform_controls(
            "/drag", scale=max(top.spacing * 3, 0.1), disable_rotations=True, visible=False
        )
        self.gizmo.on_update(lambda _: on_drag(np.array(self.gizmo.position)))
        self.update(state)
        self.aim_cameras(view_points(state, sim.scene, grasp))

    def add_object(self, index: int, visible: bool = True) -> None:
        """A box for ``sim.objects[index]`` (one just dropped in, or one of the scene's)."""
        (h,) = half_sizes(self.sim.objects[index : index + 1])
        self.objects.append(
            self.server.scene.add_box(
                f"/objects/{index}",
                color=tuple(rgb8(OBJECT_COLOR)),
                dimensions=tuple(2 * h),
                visible=visible,
            )  # fmt: skip
        )

    def update(self, state: State) -> None:
        """Move everything to ``state`` (hidden layers are not sent)."""
        top = self.sim.scene.topology
        pos = state.node_positions
        with self.server.atomic():
            broken = self.sim.broken_links() if isinstance(self.sim, Tearing) else None
            if self.mesh.visible:
                self.mesh.glb_data = surface(top, pos, broken).export(file_type="glb")
            if self.nodes.visible:
                self.nodes.points = pos.astype(np.float32)
                self.nodes.colors = rgb8(mesh_colors(pos[:, 2]))
            if self.links.visible:
                # a torn link is drawn collapsed onto its first node: gone from view
                ends = (
                    top.links
                    if broken is None
                    else np.where(broken[:, None], top.links[:, :1], top.links)
                )
                self.links.points = pos[ends].astype(np.float32)
            centres, quats, _, _ = boxes(self.sim, state, self.grasp)
            for h, c, q in zip((*self.objects, *self.pads), centres, quats, strict=True):
                h.position, h.wxyz = c, q
            if self.fingers:
                for h, c, q in zip(self.fingers, *self.finger_poses(), strict=True):
                    h.position, h.wxyz = c, q

    def finger_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (V, 3) and quaternions (V, 4) of the model's visual meshes."""
        return self.grasp.gripper.visual_poses()

    def set_visibility(self, show: Show) -> None:
        self.mesh.visible = show.mesh
        self.nodes.visible = show.nodes
        self.links.visible = show.links
        for h in (*self.objects, *self.fingers):
            h.visible = show.objects
        for h in self.pads:
            h.visible = show.objects and not self.fingers

    def show_gizmo(self, position: np.ndarray) -> None:
        self.gizmo.position = tuple(position)
        self.gizmo.visible = True

    def hide_gizmo(self) -> None:
        self.gizmo.visible = False

    def aim_cameras(self, points: np.ndarray) -> None:
        """Look at ``points`` from a three-quarter view (new clients and connected ones)."""
        lo, hi = points.min(axis=0), points.max(axis=0)
        centre = (lo + hi) / 2
        eye = centre + max(float(np.max(hi - lo)), 0.1) * np.array([0.9, -1.1, 0.8])
        self.server.initial_camera.position = eye
        self.server.initial_camera.look_at = centre
        for client in self.server.get_clients().values():
            client.camera.position = eye
            client.camera.look_at = centre

    def remove(self) -> None:
        handles = [self.mesh, self.nodes, self.links, *self.objects, *self.pads,
                   *self.fingers, self.gizmo]  # fmt: skip
        for h in (*handles, *([self.ground] if self.ground is not None else [])):
            h.remove()
