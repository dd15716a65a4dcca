"""What things look like, the same in the browser (sync) and in offscreen frames (capture):
the boxes of the objects and the gripper with their colours, and the region kept in view."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from springmesh.engines import Simulation, State
from springmesh.gripper import PAD_COLOR, PALM_COLOR, GraspRun
from springmesh.scene import Box, RigidObject, Scene

OBJECT_COLOR = (0.30, 0.45, 0.85)
GRIPPER_COLORS = np.array([PAD_COLOR, PAD_COLOR, PALM_COLOR])  # in Gripper.boxes() order


def half_sizes(objects: Sequence[RigidObject]) -> np.ndarray:
    """(K, 3) half extents of the objects' boxes (a sphere's bounding box)."""
    out = [o.half_size if isinstance(o, Box) else np.full(3, o.radius) for o in objects]
    return np.reshape(np.asarray(out, float), (-1, 3))


def boxes(
    sim: Simulation, state: State, grasp: GraspRun | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Centres (B, 3), quaternions wxyz (B, 4), half sizes (B, 3) and colours (B, 3) of the
    objects (``sim.objects``, in order), then of the gripper's pads and palm."""
    poses = state.object_poses
    centres, quats = [poses[:, :3]], [poses[:, 3:]]
    halves = [half_sizes(sim.objects)]
    colors = [np.tile(OBJECT_COLOR, (len(poses), 1))]
    if grasp is not None:
        c, q, h = grasp.gripper.boxes()
        centres.append(c)
        quats.append(q)
        halves.append(h)
        colors.append(GRIPPER_COLORS)
    c, q, h, col = (np.concatenate(a) for a in (centres, quats, halves, colors))
    return c, q, h, col


def rgb8(colors: np.ndarray | Sequence[float]) -> np.ndarray:
    """Colours in 0..1 as uint8."""
    return np.round(255 * np.asarray(colors, float)).astype(np.uint8)


def view_points(state: State, scene: Scene, grasp: GraspRun | None) -> np.ndarray:
    """Points that the camera keeps in view: the mesh now and at rest, and the grasp's top."""
    pts = [state.node_positions, scene.topology.positions]
    if grasp is not None:
        pts.append((grasp.target + [0.0, 0.0, grasp.lift + 0.1])[None])
    return np.vstack(pts)


def height_range(scene: Scene, grasp: GraspRun | None) -> tuple[float, float] | None:
    """The heights coloured blue and red: fixed during a grasp (the ground to the lifted
    corner), so that the colours do not shift as the cloth moves; None: the heights present."""
    if grasp is None:
        return None
    low = scene.ground.height if scene.ground is not None else float(grasp.target[2])
    return float(low), float(grasp.target[2] + grasp.lift)
