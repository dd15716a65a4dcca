"""OpenUSD files for Isaac Sim, Omniverse and any USD viewer (``usd-core``'s ``pxr``).

What is written:
- the mesh's surface as a ``UsdGeom.Mesh`` at /World/Mesh: points, triangles, per-vertex
  normals and the height colours (``primvars:displayColor``), on a z-up stage in metres;
- optionally the node spheres as ``UsdGeom.Points`` at /World/Nodes, widths 2 r;
- a run (``Recorder``): the mesh's points, normals and colours time-sampled at a frame rate,
  the rigid objects and gripper pads as cubes at /World/Objects and /World/Gripper with
  time-sampled poses (or a gripper model's own visual meshes at /World/Gripper/model),
  ``timeCodesPerSecond`` the frame rate (time code = frame);
- the paper's own construction for PhysX readers (rigid bodies and joints in UsdPhysics) is
  written by ``springmesh.engines.physx.usd_physics`` on these helpers: it is the PhysX
  realization's, as the MJCF writer is MuJoCo's.

Every file is written atomically.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from springmesh.errors import ParameterError, check_positive
from springmesh.io.atomic import atomic_path, check_writable
from springmesh.io.files import height_colors
from springmesh.topology import Topology

USD_SUFFIXES = (".usd", ".usda", ".usdc")


def _pxr():
    try:
        from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics, UsdShade, Vt
    except ImportError as e:  # usd-core is a dependency; a broken install says so
        raise ParameterError("out", "a USD file", f"needs the usd-core package ({e})") from None
    return Gf, Sdf, Usd, UsdGeom, UsdPhysics, UsdShade, Vt


def vertex_normals(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(N, 3) unit normals per vertex: the area-weighted sum of its triangles' normals
    (z up where a vertex has no triangle)."""
    p = np.asarray(positions, np.float64)
    t = np.asarray(triangles, np.int64)
    face = np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]])  # 2 x area, oriented
    n = np.zeros_like(p)
    for k in range(3):
        np.add.at(n, t[:, k], face)
    length = np.linalg.norm(n, axis=1)
    out = np.tile([0.0, 0.0, 1.0], (len(p), 1))
    ok = length > 0
    out[ok] = n[ok] / length[ok, None]
    return out


def _new_stage(fps: float | None = None, doc: str = ""):
    _, _, Usd, UsdGeom, *_ = _pxr()
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    if fps is not None:
        stage.SetTimeCodesPerSecond(fps)
        stage.SetFramesPerSecond(fps)
    stage.GetRootLayer().documentation = doc or "springmesh: a Mass-Spring-Damper material"
    return stage


def _mesh(stage, top: Topology, positions: np.ndarray):
    _, _, _, UsdGeom, _, _, Vt = _pxr()
    mesh = UsdGeom.Mesh.Define(stage, "/World/Mesh")
    tri = np.asarray(top.triangles, np.int32)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(tri), 3, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(tri.ravel()))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)  # a polygon mesh, as simulated
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    color = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "displayColor", _pxr()[1].ValueTypeNames.Color3fArray, UsdGeom.Tokens.vertex
    )
    _set_mesh_frame(mesh, color, top, positions, None)
    return mesh, color


def _set_mesh_frame(mesh, color, top: Topology, positions: np.ndarray, time) -> None:
    """The mesh's points, normals, colours and extent, at ``time`` (None: the default)."""
    Gf, _, Usd, _, _, _, Vt = _pxr()
    t = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
    p = np.asarray(positions, np.float64)
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(p.astype(np.float32)), t)
    normals = vertex_normals(p, top.triangles).astype(np.float32)
    mesh.GetNormalsAttr().Set(Vt.Vec3fArray.FromNumpy(normals), t)
    rgb = (height_colors(p[:, 2])[:, :3] / 255.0).astype(np.float32)
    color.Set(Vt.Vec3fArray.FromNumpy(rgb), t)
    lo, hi = p.min(axis=0), p.max(axis=0)
    mesh.GetExtentAttr().Set(
        Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]), t
    )


def _nodes(stage, positions: np.ndarray, radius: float):
    _, _, _, UsdGeom, _, _, Vt = _pxr()
    pts = UsdGeom.Points.Define(stage, "/World/Nodes")
    pts.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(positions, np.float32)))
    pts.CreateWidthsAttr(Vt.FloatArray.FromNumpy(np.full(len(positions), 2 * radius, np.float32)))
    pts.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    return pts


def _body(stage, path: str, obj) -> object:
    """A rigid object as a USD shape (a box: a unit cube scaled to its size; a sphere: its
    radius) with translate and orient ops, to pose or animate."""
    Gf, _, _, UsdGeom, *_ = _pxr()
    if hasattr(obj, "half_size"):
        shape = UsdGeom.Cube.Define(stage, path)
        shape.CreateSizeAttr(1.0)
        scale = 2.0 * np.asarray(obj.half_size, float)
    else:
        shape = UsdGeom.Sphere.Define(stage, path)
        shape.CreateRadiusAttr(float(obj.radius))
        scale = None
    xf = UsdGeom.Xformable(shape)
    xf.AddTranslateOp()
    xf.AddOrientOp()  # a quaternion (float)
    if scale is not None:
        xf.AddScaleOp().Set(Gf.Vec3f(*map(float, scale)))
    return shape


class _Pad:
    """A gripper pad as a shape: a box of ``half_size``."""

    def __init__(self, half_size) -> None:
        self.half_size = np.asarray(half_size, float)


def _set_pose(prim, pose: np.ndarray, time) -> None:
    """A cube's pose (x, y, z, qw, qx, qy, qz) at ``time`` (None: the default)."""
    Gf, _, Usd, UsdGeom, *_ = _pxr()
    t = Usd.TimeCode.Default() if time is None else Usd.TimeCode(time)
    translate, orient = UsdGeom.Xformable(prim).GetOrderedXformOps()[:2]
    translate.Set(Gf.Vec3d(*map(float, pose[:3])), t)
    w, x, y, z = map(float, pose[3:7])
    orient.Set(Gf.Quatf(w, x, y, z), t)


def check_usd_path(path: str | os.PathLike, name: str = "out") -> Path:
    """A USD output path: its suffix one of .usd, .usda, .usdc (checked before a run)."""
    return check_writable(path, USD_SUFFIXES, name)


def _save(stage, path: str | os.PathLike, name: str = "out") -> Path:
    """Write the stage to ``path`` atomically; .usda as text, .usd and .usdc as crate."""
    path = check_usd_path(path, name)
    with atomic_path(path, suffix=".usdc" if path.suffix.lower() == ".usd" else None) as tmp:
        if not stage.GetRootLayer().Export(str(tmp)):
            raise ParameterError(name, str(path), "USD could not write it")
    return path


def write_mesh(
    top: Topology,
    path: str | os.PathLike,
    positions: np.ndarray | None = None,
    node_radius: float | None = None,
) -> Path:
    """The topology's surface (at ``positions``) as a USD file; ``node_radius``: also the node
    spheres as points of that radius."""
    p = top.positions if positions is None else np.asarray(positions, np.float64)
    stage = _new_stage(doc="springmesh: a Mass-Spring-Damper material's surface")
    _mesh(stage, top, p)
    if node_radius is not None:
        _nodes(stage, p, check_positive("node_radius", node_radius))
    return _save(stage, path)


def _part(stage, path: str, part) -> object:
    """A rigid visual mesh (``part``: vertices, faces, rgba, in its own frame) as a
    ``UsdGeom.Mesh`` with translate and orient ops, to animate."""
    Gf, _, _, UsdGeom, _, _, Vt = _pxr()
    mesh = UsdGeom.Mesh.Define(stage, path)
    faces = np.asarray(part.faces, np.int32)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(part.vertices, np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(faces), 3, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.ravel()))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateDisplayColorAttr([Gf.Vec3f(*map(float, part.rgba[:3]))])
    xf = UsdGeom.Xformable(mesh)
    xf.AddTranslateOp()
    xf.AddOrientOp()
    return mesh


class Recorder:
    """A run as time samples: ``offer`` the simulation after each step; a frame is taken each
    1/fps seconds of simulated time (the first at once). ``write`` saves the file.

    ``parts``: a gripper model's visual meshes (each with ``vertices``, ``faces``, ``rgba``),
    written once at /World/Gripper/model and posed at every frame by
    ``part_poses()`` (world positions (V, 3), quaternions (V, 4)); the pads' boxes are then
    left out, as the viewer leaves them out."""

    def __init__(
        self, sim, fps: float = 30.0, pad_half_size=None, parts=(), part_poses=None
    ) -> None:
        self.fps = check_positive("fps", fps)
        self.pad = _Pad((0.01, 0.01, 0.01) if pad_half_size is None else pad_half_size)
        self.sim = sim
        scene = sim.scene
        self.top = scene.topology
        self.stage = _new_stage(self.fps, "springmesh: a simulated run (time code = frame)")
        self.mesh, self.color = _mesh(self.stage, self.top, self.top.positions)
        self._shapes: dict[str, object] = {}
        self._parts = [
            _part(self.stage, f"/World/Gripper/model/part_{i}", p) for i, p in enumerate(parts)
        ]
        self._part_poses = part_poses if self._parts else None
        self._start = sim.time
        self._frames = 0

    def _shape(self, path: str, obj) -> object:
        if path not in self._shapes:
            self._shapes[path] = _body(self.stage, path, obj)
        return self._shapes[path]

    def offer(self, sim=None) -> None:
        """Take a frame if one is due at the simulation's time."""
        sim = sim or self.sim
        frame = self._frames
        due = self._start + frame / self.fps
        if sim.time + 1e-9 < due:
            return
        state = sim.state()
        _set_mesh_frame(self.mesh, self.color, self.top, state.node_positions, frame)
        for k, obj in enumerate(getattr(sim, "objects", ())):
            shape = self._shape(f"/World/Objects/object_{k}", obj)
            _set_pose(shape.GetPrim(), state.object_poses[k], frame)
        if self._part_poses is not None:
            for part, c, q in zip(self._parts, *self._part_poses(), strict=True):
                _set_pose(part.GetPrim(), np.concatenate([c, q]), frame)
        kinematic = getattr(sim, "kinematic_poses", None)
        if kinematic is not None and self._part_poses is None:
            for i, pose in enumerate(kinematic()):
                shape = self._shape(f"/World/Gripper/pad_{i}", self.pad)
                _set_pose(shape.GetPrim(), pose, frame)
        self._frames += 1

    @property
    def frames(self) -> int:
        return self._frames

    def write(self, path: str | os.PathLike, name: str = "out") -> Path:
        self.stage.SetStartTimeCode(0)
        self.stage.SetEndTimeCode(max(0, self._frames - 1))
        return _save(self.stage, path, name)
