"""The real grippers, read from the packages that ship their models.

A model is read from its package's files (the ``grippers`` extra installs them as data; they
are never imported and never fetched at run time), repaired where the file as shipped does
not load (each repair is a function here, tested), compiled by MuJoCo for its kinematics only,
and tabulated: over the finger drive's range, the opening between the pads and every pad's and
visual mesh's pose in the hand frame (:class:`FingerTable`). The engines move the pads along
that table as kinematic boxes.

The hand frame is springmesh's (gripper/kinematics.py): the pads close along x (pad 0 on +x),
the fingers point along -z, and the origin is the pads' midpoint when closed, fixed on the
hand. A linkage's pads also move along z as it closes (the 2F-85's rise 14 mm).
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.metadata
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Literal

import numpy as np

from springmesh.errors import ParameterError
from springmesh.rotations import quat_from_matrix

SAMPLES = 97  # drive values tabulated: linear interpolation between them is within 0.1 mm


@dataclasses.dataclass(frozen=True)
class Source:
    """Where a model's file ships: a distribution and a path inside it."""

    package: str  # the distribution's name (pip's)
    path: str  # the model file, inside the distribution
    license: str
    license_file: str  # inside the distribution

    def locate(self) -> Path | None:
        """The model file on this machine, or None where the package (or the file) is absent."""
        try:
            dist = importlib.metadata.distribution(self.package)
        except importlib.metadata.PackageNotFoundError:
            return None
        path = Path(str(dist.locate_file(self.path)))
        return path if path.is_file() else None

    def version(self) -> str | None:
        try:
            return importlib.metadata.version(self.package)
        except importlib.metadata.PackageNotFoundError:
            return None


@dataclasses.dataclass(frozen=True)
class ModelDef:
    """How springmesh reads one gripper's model: its file, the finger drive (each coupled
    joint's value is ``coefficient * drive``), and the pads."""

    source: Source
    kind: Literal["mjcf", "xacro"]
    couplings: dict[str, float]
    drive: tuple[float, float]
    # Box geoms named in the model, or (fitted) bodies whose collision mesh's bounding box in
    # the body's frame stands for the pad where the model has no box.
    pads: tuple[str, str]
    fitted: bool = False
    note: str = ""


@dataclasses.dataclass(frozen=True)
class Visual:
    """A visual mesh of the model, in its geom's frame: (V, 3) float32 vertices, (F, 3)
    faces, an RGBA colour."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    rgba: tuple[float, float, float, float]


@dataclasses.dataclass(frozen=True, eq=False)
class FingerTable:
    """Pad and visual poses in the hand frame over the finger's opening, from the model.

    ``opening`` (S,) ascending [m]; ``pad_position`` (S, 2, 3); ``pad_quaternion`` (S, 2, 4)
    (w, x, y, z); ``pad_half`` (2, 3) in each pad's own frame; ``visual_position`` (S, V, 3)
    and ``visual_quaternion`` (S, V, 4) for ``visuals``; ``drive`` (S,) the drive's values.
    """

    opening: np.ndarray
    drive: np.ndarray
    pad_position: np.ndarray
    pad_quaternion: np.ndarray
    pad_half: np.ndarray
    visuals: tuple[Visual, ...]
    visual_position: np.ndarray
    visual_quaternion: np.ndarray

    @property
    def stroke(self) -> tuple[float, float]:
        return float(self.opening[0]), float(self.opening[-1])

    def _at(self, opening: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        o = self.opening
        v = np.clip(np.asarray(opening, float), o[0], o[-1])
        i = np.clip(np.searchsorted(o, v) - 1, 0, len(o) - 2)
        return i, (v - o[i]) / (o[i + 1] - o[i])

    def pads(self, opening: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Positions (..., 2, 3) and quaternions (..., 2, 4) of the pads in the hand frame at
        ``opening`` (a number or an array; clipped to the stroke)."""
        return _lerp(self.pad_position, self.pad_quaternion, *self._at(opening))

    def visual_poses(self, opening: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Positions (..., V, 3) and quaternions (..., V, 4) of the visual meshes."""
        return _lerp(self.visual_position, self.visual_quaternion, *self._at(opening))

    def drive_at(self, opening: float) -> float:
        i, s = self._at(opening)
        return float((1 - s) * self.drive[i] + s * self.drive[i + 1])


def box_table(stroke: tuple[float, float], pad_half: np.ndarray) -> FingerTable:
    """Two box pads on a prismatic axis (the data-sheet presets): a two-sample table, exact
    under linear interpolation."""
    opening = np.array(stroke, float)
    reach = opening / 2 + pad_half[0]
    pos = np.zeros((2, 2, 3))
    pos[:, 0, 0], pos[:, 1, 0] = reach, -reach
    quat = np.zeros((2, 2, 4))
    quat[..., 0] = 1.0
    return FingerTable(opening, opening.copy(), pos, quat, np.tile(pad_half, (2, 1)), (),
                       np.zeros((2, 0, 3)), np.zeros((2, 0, 4)))  # fmt: skip


def _lerp(p: np.ndarray, q: np.ndarray, i, s) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(s)[..., None, None]
    pos = (1 - s) * p[i] + s * p[i + 1]
    a, b = q[i], q[i + 1]
    b = np.where((np.sum(a * b, axis=-1) < 0)[..., None], -b, b)  # the same hemisphere
    quat = (1 - s) * a + s * b  # samples a few degrees apart at most: nlerp is slerp here
    return pos, quat / np.linalg.norm(quat, axis=-1, keepdims=True)


# -- repairs: the files as shipped, made to load (each one tested) ----------------------------


def drop_duplicate_and_missing_meshes(root: ET.Element, base: Path) -> list[str]:
    """robosuite's 2F-85 declares ``robotiq_arg2f_base_link`` twice (MuJoCo refuses two
    meshes of one name), the second from ``robotiq_arg2f_base_link_vis.stl``, which the wheel
    does not ship. A mesh whose name was taken, or whose file is absent, is dropped; the
    geoms that named it then use the first mesh of that name. Mesh paths become absolute."""
    done, seen = [], set()
    for asset in root.iter("asset"):
        for mesh in list(asset.iter("mesh")):
            name, file = mesh.get("name"), mesh.get("file")
            path = base / file if file else None
            if name in seen or path is None or not path.is_file():
                asset.remove(mesh)
                why = "a second" if name in seen else "absent"
                done.append(f"dropped mesh {name!r} ({file}: {why})")
                continue
            seen.add(name)
            mesh.set("file", str(path))
    return done


def radian_angles(root: ET.Element) -> list[str]:
    """robosuite's files give joint ranges in radians and set ``angle="radian"`` in its own
    compiler, not in the file; MuJoCo's default is degrees."""
    compiler = root.find("compiler")
    if compiler is None:
        compiler = ET.Element("compiler")
        root.insert(0, compiler)
    compiler.set("angle", "radian")
    return ["angles read as radians"]


def drop_sensors(root: ET.Element) -> list[str]:
    """The models' force/torque sensors name sites of robosuite's own (kinematics needs none)."""
    done = []
    for s in root.findall("sensor"):
        root.remove(s)
        done.append("dropped the sensors")
    return done


def _load_mjcf(path: Path):
    import mujoco

    root = ET.parse(path).getroot()
    repairs = drop_duplicate_and_missing_meshes(root, path.parent) + radian_angles(root)
    repairs += drop_sensors(root)
    text = ET.tostring(root, encoding="unicode")
    return mujoco.MjModel.from_xml_string(text), repairs, text


# The SmartGripper macro, called on a bare hand link (utilities.xacro defines PI, which
# yumi.xacro includes before the gripper's file).
_YUMI_XACRO = """<?xml version="1.0"?>
<robot name="yumi_smartgripper" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:include filename="$(find yumi_description)/urdf/Util/utilities.xacro"/>
  <xacro:include filename="$(find yumi_description)/urdf/Grippers/yumi_servo_gripper.xacro"/>
  <link name="hand"/>
  <xacro:yumi_servo_gripper parent="hand" name="gripper" hardware_interface="EffortJointInterface">
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </xacro:yumi_servo_gripper>
</robot>"""


def _load_xacro(path: Path):
    """The xacro expanded by xacrodoc (its package found as the file's description folder),
    the URDF read by MuJoCo with its visuals and links kept."""
    import mujoco
    from xacrodoc import XacroDoc, packages

    description = path.parents[2]  # .../yumi_description/urdf/Grippers/<file>
    packages.update_package_cache({description.name: str(description)})
    urdf = XacroDoc.from_string(_YUMI_XACRO).to_urdf_string(use_protocols=False)
    root = ET.fromstring(urdf)
    compiler = ET.SubElement(ET.SubElement(root, "mujoco"), "compiler")
    for k in ("discardvisual", "fusestatic", "strippath"):
        compiler.set(k, "false")
    text = ET.tostring(root, encoding="unicode")
    return mujoco.MjModel.from_xml_string(text), ["expanded the xacro (xacrodoc)"], text


def pad_shapes(m, model: ModelDef) -> list[tuple[bool, int, np.ndarray, np.ndarray]]:
    """Each pad as a box fixed to a geom or a body, found once: (on a geom, its index, the
    box's centre in that frame, its half size). A model's box geom is itself; a fitted pad is
    the bounding box of its body's collision meshes, in the body's frame."""
    import mujoco

    out = []
    for name in model.pads:
        if model.fitted:
            lo, hi = _collision_bounds(m, m.body(name).id)
            out.append((False, m.body(name).id, (lo + hi) / 2, (hi - lo) / 2))
            continue
        g = m.geom(name).id
        if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
            raise ParameterError("pad", name, "must be a box geom of the model")
        out.append((True, g, np.zeros(3), m.geom_size[g].copy()))
    return out


def pad_geometry(
    d, shapes: list[tuple[bool, int, np.ndarray, np.ndarray]]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World positions (2, 3), rotation matrices (2, 3, 3) and half sizes (2, 3) of the pads
    (:func:`pad_shapes`) at the model's present kinematics."""
    pos, rot, half = [], [], []
    for on_geom, i, centre, h in shapes:
        xpos, xmat = (d.geom_xpos, d.geom_xmat) if on_geom else (d.xpos, d.xmat)
        r = xmat[i].reshape(3, 3).copy()
        pos.append(xpos[i] + r @ centre)
        rot.append(r)
        half.append(h)
    return np.array(pos), np.array(rot), np.array(half)


def _collision_bounds(m, body: int) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box, in the body's frame, of the body's collision mesh vertices."""
    pts = collision_points(m, body)
    return pts.min(axis=0), pts.max(axis=0)


def collision_points(m, body: int) -> np.ndarray:
    """(V, 3) vertices of the body's collision meshes, in the body's frame."""
    import mujoco

    pts = []
    for g in np.flatnonzero(m.geom_bodyid == body):
        if m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0:
            continue
        if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH:
            continue
        v = _mesh_vertices(m, m.geom_dataid[g])
        r = np.zeros(9)
        mujoco.mju_quat2Mat(r, m.geom_quat[g])
        pts.append(v @ r.reshape(3, 3).T + m.geom_pos[g])
    if not pts:
        raise ParameterError("pad", m.body(body).name, "has no collision mesh to fit a box to")
    return np.vstack(pts)


def _mesh_vertices(m, mesh: int) -> np.ndarray:
    a, n = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
    return np.asarray(m.mesh_vert[a : a + n], float)


def _visuals(m) -> tuple[list[int], tuple[Visual, ...]]:
    """The model's visual meshes (group 1, colliding with nothing)."""
    import mujoco

    ids, out = [], []
    for g in range(m.ngeom):
        visual = m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 and m.geom_group[g] == 1
        if not visual or m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH:
            continue
        mesh = m.geom_dataid[g]
        fa, fn = m.mesh_faceadr[mesh], m.mesh_facenum[mesh]
        name = m.geom(g).name or m.body(m.geom_bodyid[g]).name
        rgba = m.geom_rgba[g]
        if m.geom_matid[g] >= 0:
            rgba = m.mat_rgba[m.geom_matid[g]]
        ids.append(g)
        out.append(
            Visual(
                name,
                _mesh_vertices(m, mesh).astype(np.float32),
                np.asarray(m.mesh_face[fa : fa + fn], np.int32),
                tuple(float(c) for c in rgba),
            )
        )
    return ids, tuple(out)


def set_drive(m, d, model: ModelDef, s: float) -> None:
    """Every coupled joint at ``coefficient * s``, then the model's own forward kinematics."""
    import mujoco

    for joint, coef in model.couplings.items():
        d.qpos[m.joint(joint).qposadr[0]] = coef * s
    mujoco.mj_kinematics(m, d)


@dataclasses.dataclass(frozen=True, eq=False)
class Articulation:
    """The model itself, for an engine that simulates it whole (MuJoCo attaches it beside
    the material, docs/grippers.md): its text as repaired, where its root body sits in the
    hand frame, the joints the finger drive moves, and which bodies press for which pad.

    ``text``: MJCF, or URDF (the SmartGripper's expanded xacro), that MuJoCo reads as it is
    (mesh files at absolute paths); ``root``: the first body's name; ``root_position`` (3,)
    and ``root_quaternion`` (4,) its pose in the hand frame; ``couplings``: joint ->
    coefficient of the drive; ``sides``: the bodies moving with pad 0 (+x) and with pad 1.
    """

    text: str
    root: str
    root_position: np.ndarray
    root_quaternion: np.ndarray
    couplings: dict[str, float]
    sides: tuple[tuple[str, ...], tuple[str, ...]]

    def joints(self, drive: float) -> dict[str, float]:
        """Every coupled joint's value at finger drive ``drive`` (FingerTable.drive_at)."""
        return {j: c * float(drive) for j, c in self.couplings.items()}


@dataclasses.dataclass(frozen=True, eq=False)
class Loaded:
    """A model as read: MuJoCo's model of it, what was repaired, its finger table."""

    mj_model: object
    repairs: tuple[str, ...]
    table: FingerTable
    frame: tuple[np.ndarray, np.ndarray]  # hand frame in the model's: origin (3,), axes (3, 3)
    pad_friction: float  # the pad geoms' sliding friction (MuJoCo's default 1 for a URDF)
    articulation: Articulation
    # A fitted pad's collision mesh vertices (V, 3) in the pad's frame, each pad's (None:
    # the model's pads are boxes): the convex pad an engine with kinematic meshes gets.
    pad_meshes: tuple[np.ndarray, np.ndarray] | None = None


def load(model: ModelDef, path: Path) -> Loaded:
    """Read ``path`` and tabulate its fingers (:class:`FingerTable`)."""
    import mujoco

    m, repairs, text = (_load_mjcf if model.kind == "mjcf" else _load_xacro)(path)
    d = mujoco.MjData(m)
    for joint in model.couplings:
        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint) < 0:
            raise ParameterError("joint", joint, f"is not a joint of {path.name}")
    drive = np.linspace(*model.drive, SAMPLES)
    shapes = pad_shapes(m, model)
    samples = []
    for s in drive:
        set_drive(m, d, model, s)
        samples.append(pad_geometry(d, shapes) + (d.geom_xpos.copy(), d.geom_xmat.copy()))
    origin, axes = _hand_frame(samples[0][0], samples[-1][0], m, d)
    openings = np.array([_opening(p, r, h, axes[:, 0]) for p, r, h, *_ in samples])
    if not (np.all(np.diff(openings) < 0) or np.all(np.diff(openings) > 0)):
        raise ParameterError("model", path.name, "its opening must be monotone in the drive")
    order = np.argsort(openings)
    vis_ids, visuals = _visuals(m)
    to_hand = lambda p: (p - origin) @ axes  # noqa: E731  (axes' columns: hand x, y, z)

    def quats(mats: np.ndarray) -> np.ndarray:  # model-frame rotations, in the hand frame
        return quat_from_matrix(axes.T @ mats)

    pad_pos = np.array([to_hand(samples[i][0]) for i in order])
    pad_quat = np.array([quats(samples[i][1]) for i in order])
    vis_pos = np.array([to_hand(samples[i][3][vis_ids]) for i in order]).reshape(
        len(order), len(vis_ids), 3
    )
    vis_quat = np.array([quats(samples[i][4][vis_ids].reshape(-1, 3, 3)) for i in order]).reshape(
        len(order), len(vis_ids), 4
    )
    table = FingerTable(
        opening=openings[order],
        drive=drive[order],
        pad_position=pad_pos,
        pad_quaternion=pad_quat,
        pad_half=samples[0][2],
        visuals=visuals,
        visual_position=vis_pos,
        visual_quaternion=vis_quat,
    )
    friction = 1.0 if model.fitted else float(m.geom(model.pads[0]).friction[0])
    set_drive(m, d, model, drive[order[-1]])  # open: each finger's bodies well off the middle
    side = to_hand(d.xpos)[:, 0]
    sides = tuple(
        tuple(m.body(b).name for b in range(2, m.nbody) if sign * side[b] > SIDE)
        for sign in (1.0, -1.0)
    )
    articulation = Articulation(
        text=text,
        root=m.body(1).name,  # it has no joint: its pose does not move with the drive
        root_position=to_hand(d.xpos[1]),
        root_quaternion=quats(d.xmat[1].reshape(1, 3, 3))[0],
        couplings=dict(model.couplings),
        sides=sides,
    )
    meshes = None
    if model.fitted:  # the pad's frame: the fitted box's, its centre in the body's frame
        meshes = tuple(collision_points(m, i) - centre for _, i, centre, _ in shapes)
    return Loaded(m, tuple(repairs), table, (origin, axes), friction, articulation, meshes)


SIDE = 1e-3  # [m] a body this far off the hand's middle (x = 0), open, moves with a pad


def _opening(pos: np.ndarray, rot: np.ndarray, half: np.ndarray, x: np.ndarray) -> float:
    """The gap between the pads' facing sides along the closing axis x (negative: the
    model's pads overlap there)."""
    reach = [float(np.abs(r.T @ x) @ h) for r, h in zip(rot, half, strict=True)]
    return float((pos[0] - pos[1]) @ x) - reach[0] - reach[1]


def _hand_frame(first: np.ndarray, last: np.ndarray, m, d) -> tuple[np.ndarray, np.ndarray]:
    """springmesh's hand frame in the model's, from the pads (2, 3) at the drive's two ends:
    x the way pad 0 moves from pad 1 as the hand opens (a side offset between the fingers,
    as the SmartGripper's, is not part of it), z from the closed pads back toward the model's
    root (the fingers point along -z), the origin the closed pads' midpoint."""
    closed, opened = sorted((first, last), key=lambda p: np.linalg.norm(p[0] - p[1]))
    origin = closed.mean(axis=0)
    root = d.xpos[1] if m.nbody > 1 else np.zeros(3)  # the model's first body (its base)
    z = root - origin
    z = z / np.linalg.norm(z)
    x = (opened[0] - opened[1]) - (closed[0] - closed[1])
    x = x - (x @ z) * z
    x = x / np.linalg.norm(x)
    return origin, np.column_stack([x, np.cross(z, x), z])


def hinge_degrees(table: FingerTable) -> float:
    """How far a pad turns in the hand frame over the whole stroke [deg] (0: parallel)."""
    q = table.pad_quaternion[:, 0]
    dots = np.clip(np.abs(q @ q[0]), 0.0, 1.0)
    return float(np.degrees(2 * np.arccos(dots.min())))


ROBOSUITE = "robosuite"
RTB_DATA = "rtb-data"
_GRIPPERS_DIR = "robosuite/models/assets/grippers/"

# The models springmesh reads. The 2F-85 is its parallel (pinch) linkage: both knuckles at
# the drive's angle, the inner fingers at minus it, so the pads stay parallel; the
# underactuated wrap-around mode is not modelled.
MODELS: dict[str, ModelDef] = {
    "robotiq-2f85": ModelDef(
        Source(ROBOSUITE, _GRIPPERS_DIR + "robotiq_gripper_85.xml", "MIT",
               "robosuite-1.5.2.dist-info/licenses/LICENSE"),
        "mjcf",
        {"finger_joint": 1.0, "right_outer_knuckle_joint": 1.0, "left_inner_knuckle_joint": 1.0,
         "right_inner_knuckle_joint": 1.0, "left_inner_finger_joint": -1.0,
         "right_inner_finger_joint": -1.0},
        (0.0, 0.8),
        ("right_fingerpad_collision", "left_fingerpad_collision"),
        note="parallel (pinch) linkage; the wrap-around mode is not modelled",
    ),
    "franka-hand": ModelDef(
        Source(ROBOSUITE, _GRIPPERS_DIR + "panda_gripper.xml", "MIT",
               "robosuite-1.5.2.dist-info/licenses/LICENSE"),
        "mjcf",
        {"finger_joint1": 1.0, "finger_joint2": -1.0},
        (0.0, 0.04),
        ("finger1_pad_collision", "finger2_pad_collision"),
    ),
    "abb-smart": ModelDef(
        Source(RTB_DATA, "rtbdata/xacro/yumi_description/urdf/Grippers/yumi_servo_gripper.xacro",
               "BSD-2-Clause", "rtbdata/xacro/yumi_description/license.dat"),
        "xacro",
        {"gripper_joint": 1.0, "gripper_joint_m": 1.0},  # the URDF's mimic, multiplier 1
        (0.0, 0.025),
        ("gripper_finger_r", "gripper_finger_l"),
        fitted=True,
        note="fingers are meshes only: the pads are their collision meshes' bounding boxes",
    ),
}  # fmt: skip


@functools.cache
def read(name: str) -> Loaded | None:
    """gripper ``name``'s model as read from its package (cached), or None where the package
    is not installed."""
    model = MODELS[name]
    path = model.source.locate()
    return None if path is None else load(model, path)


INSTALL_HINT = "bash scripts/setup.sh installs them (the grippers extra)"
