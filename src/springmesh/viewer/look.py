"""What things look like, the same in the browser (sync) and in offscreen frames (capture):
the boxes of the objects and the gripper with their colours, the gripper model's own finger
meshes where it has them, and the region kept in view."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from springmesh.engines import Simulation, State
from springmesh.gripper import PAD_COLOR, PALM_COLOR, GraspRun
from springmesh.gripper.models import Visual
from springmesh.rotations import rotation
from springmesh.scene import Box, RigidObject, Scene

OBJECT_COLOR = (0.30, 0.45, 0.85)
GRIPPER_COLORS = np.array([PAD_COLOR, PAD_COLOR, PALM_COLOR])  # in Gripper.boxes() order


def half_sizes(objects: Sequence[RigidObject]) -> np.ndarray:
    """(K, 3) half extents of the objects' boxes (a sphere's bounding box)."""
    out = [o.half_size if isinstance(o, Box) else np.full(3, o.radius) for o in objects]
    return np.reshape(np.asarray(out, float), (-1, 3))


def boxes(
    sim: Simulation, state: State, grasp: GraspRun | None, gripper: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Centres (B, 3), quaternions wxyz (B, 4), half sizes (B, 3) and colours (B, 3) of the
    objects (``sim.objects``, in order), then (``gripper``) of the gripper's pads and palm."""
    poses = state.object_poses
    centres, quats = [poses[:, :3]], [poses[:, 3:]]
    halves = [half_sizes(sim.objects)]
    colors = [np.tile(OBJECT_COLOR, (len(poses), 1))]
    if grasp is not None and gripper:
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


# An offscreen frame draws every face in matplotlib (the browser's viewer takes the meshes
# whole): each visual mesh is decimated toward this many faces there. Measured on a 640 x 480
# frame: Robotiq 2F-85 15,774 -> 13,180 faces (its nine meshes are small), 0.24 s a frame;
# SmartGripper 161,263 -> 31,935 (its faces barely share edges, which decimation keeps; 1.5 s
# once), 0.35 s; Franka hand 8,326 -> 2,747, 0.05 s.
FRAME_FACES = 1500


_FRAME_MESHES: dict[tuple[int, int], tuple[Visual, np.ndarray, np.ndarray]] = {}


def _frame_mesh(visual: Visual, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """A visual mesh's vertices and faces for offscreen frames (quadric decimation), made
    once per mesh (the models are read once per process; the entry keeps its mesh alive, so
    that its id is not reused)."""
    key = (id(visual), max_faces)
    if key not in _FRAME_MESHES:
        v, f = np.asarray(visual.vertices, float), np.asarray(visual.faces, np.int64)
        if len(f) > max_faces:
            try:  # the grippers extra has it; without it the frame draws every face
                import fast_simplification
            except ImportError:
                fast_simplification = None
            if fast_simplification is not None:
                v, f = fast_simplification.simplify(v, f, target_count=max_faces)
        _FRAME_MESHES[key] = (visual, np.asarray(v, float), np.asarray(f, np.int64))
    return _FRAME_MESHES[key][1:]


def finger_triangles(
    grasp: GraspRun, max_faces: int = FRAME_FACES
) -> tuple[np.ndarray, np.ndarray]:
    """The model's visual meshes where the fingers are now, for offscreen frames: (F, 3, 3)
    world triangles and (F, 3) their colours (none where the gripper is a box preset)."""
    visuals = grasp.spec.table.visuals
    if not visuals:
        return np.zeros((0, 3, 3)), np.zeros((0, 3))
    tris, colors = [], []
    for v, c, q in zip(visuals, *grasp.gripper.visual_poses(), strict=True):
        vert, faces = _frame_mesh(v, max_faces)
        tris.append(c + rotation(q).apply(vert)[faces])
        colors.append(np.tile(np.asarray(v.rgba[:3], float), (len(faces), 1)))
    return np.concatenate(tris), np.concatenate(colors)
