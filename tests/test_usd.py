"""OpenUSD export read back with pxr: the surface, the node points, a simulated run's time
samples, a grasp's pads, and the paper's construction in UsdPhysics against the topology and
the material."""

import os
import stat

import numpy as np
import pytest

import springmesh as sm
from springmesh import engines, measure
from springmesh.cli import main
from springmesh.engines.physx.usd_physics import write_physics
from springmesh.experiment import run_scene
from springmesh.io import usd
from springmesh.rest import RestCriterion
from springmesh.scene import Box, Ground, Scene

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom, UsdPhysics  # noqa: E402


def _open(path):
    stage = Usd.Stage.Open(str(path))
    assert stage is not None
    return stage


@pytest.mark.parametrize("suffix", [".usda", ".usd", ".usdc"])
def test_the_surface_reads_back_as_the_topology(tmp_path, suffix):
    top = sm.beehive((4, 5), size=(2.0, 2.5))
    out = tmp_path / f"m{suffix}"
    assert main(["export", "beehive", "--cells", "4", "5", "--size", "2", "2.5", "--usd-nodes",
                 "--out", str(out)]) == 0  # fmt: skip
    stage = _open(out)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetDefaultPrim().GetPath() == "/World"
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Mesh"))
    points = np.array(mesh.GetPointsAttr().Get())
    np.testing.assert_allclose(points, top.positions, atol=1e-6)
    assert list(mesh.GetFaceVertexCountsAttr().Get()) == [3] * len(top.triangles)
    np.testing.assert_array_equal(
        np.array(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3), top.triangles
    )
    normals = np.array(mesh.GetNormalsAttr().Get())
    np.testing.assert_allclose(normals, np.tile([0, 0, 1.0], (top.n_nodes, 1)), atol=1e-6)
    colors = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("displayColor")
    assert colors.GetInterpolation() == UsdGeom.Tokens.vertex
    assert len(colors.Get()) == top.n_nodes
    nodes = UsdGeom.Points(stage.GetPrimAtPath("/World/Nodes"))
    assert len(nodes.GetPointsAttr().Get()) == top.n_nodes
    np.testing.assert_allclose(nodes.GetWidthsAttr().Get(), 2 * top.spacing, rtol=1e-6)
    mode = stat.S_IMODE(os.stat(out).st_mode)
    assert mode & 0o044, oct(mode)  # readable beyond the owner, as the umask allows


def test_vertex_normals_follow_a_bent_sheet():
    top = sm.grid((2, 1), size=(2.0, 1.0))
    p = top.positions.copy()
    p[:, 2] = 0.5 * p[:, 0]  # a plane tilted about y: normal (-0.5, 0, 1) normalised
    n = usd.vertex_normals(p, top.triangles)
    np.testing.assert_allclose(n, np.tile([-0.5, 0, 1] / np.sqrt(1.25), (len(p), 1)), atol=1e-12)


def test_a_run_is_time_sampled_at_its_frame_rate_and_ends_where_the_simulation_does(tmp_path):
    scene = Scene(sm.grid((4, 4), size=(2, 2)), sm.Material(k=20), (Box(edge=0.6, mass=1),))
    sim = engines.build(scene, "msd")
    rec = usd.Recorder(sim, fps=20.0)
    rec.offer()
    for _ in range(37):  # 0.37 s: frames at 0, 0.05, ... 0.35
        sim.step(1)
        rec.offer()
    assert rec.frames == 8
    path = rec.write(tmp_path / "run.usdc")
    stage = _open(path)
    assert stage.GetTimeCodesPerSecond() == 20.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 7.0)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Mesh"))
    assert mesh.GetPointsAttr().GetTimeSamples() == [float(i) for i in range(8)]
    first = np.array(mesh.GetPointsAttr().Get(0))
    np.testing.assert_allclose(first, scene.topology.positions, atol=1e-6)
    cube = stage.GetPrimAtPath("/World/Objects/object_0")
    assert cube.GetTypeName() == "Cube"
    translate = UsdGeom.Xformable(cube).GetOrderedXformOps()[0]
    assert len(translate.GetTimeSamples()) == 8
    z0, z7 = translate.Get(0)[2], translate.Get(7)[2]
    assert z7 < z0  # the cube fell onto the sheet
    sim.step(0)  # the state at 0.37 s; frame 7 is the state at 0.35 s, and it moved between
    assert not np.allclose(np.array(mesh.GetPointsAttr().Get(7)), sim.state().node_positions)


def test_recording_a_run_does_not_change_its_physics():
    scene = Scene(sm.grid((4, 4), size=(2, 2)), sm.Material(k=20), (Box(edge=0.6, mass=1),))
    crit = RestCriterion(max_time=1.0)
    plain, _ = run_scene(scene, "msd", None, crit)
    calls = []
    recorded, _ = run_scene(scene, "msd", None, crit, on_step=calls.append)
    assert recorded.d_mean == plain.d_mean and recorded.sim_time == plain.sim_time
    assert len(calls) == round(plain.sim_time / scene.dt) + 1  # once built, then every step


def test_simulate_writes_its_run_and_the_last_frame_is_at_rest(tmp_path, capsys):
    out = tmp_path / "run.usda"
    args = ["simulate", "grid", "--cells", "6", "6", "--size", "4", "4", "--engine", "msd",
            "--cube-mass", "2", "--cube-edge", "1.5", "--fps", "25", "--out", str(out),
            "--json"]  # fmt: skip
    assert main(args) == 0
    import json

    data = json.loads(capsys.readouterr().out)
    stage = _open(out)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Mesh"))
    samples = mesh.GetPointsAttr().GetTimeSamples()
    assert len(samples) == data["frames"] == int(data["sim_time"] * 25 + 1e-6) + 1
    top = sm.grid((6, 6), size=(4, 4))
    last = np.array(mesh.GetPointsAttr().Get(samples[-1]), np.float64)
    fixed = sm.Material().fixed_nodes(top)
    assert measure.d_mean(top.positions, last, fixed) == pytest.approx(data["d_mean"], rel=1e-3)


def test_a_grasp_writes_the_pads_time_sampled(tmp_path, capsys):
    # OnRobot RG2: no package ships its model, so its pads are the data sheet's boxes
    out = tmp_path / "grasp.usdc"
    args = ["grasp", "--engine", "msd", "--gripper", "onrobot-rg2", "--cells", "6", "6",
            "--size", "0.3", "0.3", "--usd", str(out), "--json"]  # fmt: skip
    assert main(args) == 0
    stage = _open(out)
    pads = [stage.GetPrimAtPath(f"/World/Gripper/pad_{i}") for i in range(2)]
    assert all(p.IsValid() and p.GetTypeName() == "Cube" for p in pads)
    ops = UsdGeom.Xformable(pads[0]).GetOrderedXformOps()
    heights = [ops[0].Get(t)[2] for t in ops[0].GetTimeSamples()]
    assert max(heights) - min(heights) > 0.05  # the hand lifted
    scale = np.array(ops[2].Get())
    from springmesh.gripper import preset

    np.testing.assert_allclose(scale, 2 * preset("onrobot-rg2").pad_half_size, rtol=1e-6)


def test_a_grasp_with_a_model_writes_its_finger_meshes_time_sampled(tmp_path, capsys):
    from springmesh.gripper import preset

    visuals = preset("robotiq-2f85").table.visuals
    if not visuals:
        pytest.skip("robosuite (the grippers extra) is not installed")
    out = tmp_path / "grasp.usda"
    args = ["grasp", "--engine", "msd", "--gripper", "robotiq-2f85", "--cells", "6", "6",
            "--size", "0.3", "0.3", "--usd", str(out), "--json"]  # fmt: skip
    assert main(args) == 0
    stage = _open(out)
    assert not stage.GetPrimAtPath("/World/Gripper/pad_0").IsValid()  # the model's, not boxes
    parts = [stage.GetPrimAtPath(f"/World/Gripper/model/part_{i}") for i in range(len(visuals))]
    assert all(p.IsValid() and p.GetTypeName() == "Mesh" for p in parts)
    mesh = UsdGeom.Mesh(parts[0])
    assert len(mesh.GetPointsAttr().Get()) == len(visuals[0].vertices)
    assert len(mesh.GetFaceVertexIndicesAttr().Get()) == 3 * len(visuals[0].faces)
    ops = UsdGeom.Xformable(parts[0]).GetOrderedXformOps()
    heights = [ops[0].Get(t)[2] for t in ops[0].GetTimeSamples()]
    assert max(heights) - min(heights) > 0.05  # the fingers went up with the hand


def _physics(tmp_path, joint, model="unity"):
    top = sm.grid((3, 2), size=(3.0, 2.0))
    mat = sm.Material(joint=joint, spring_model=model, k=12.0, c=1.5, break_force=50.0)
    scene = Scene(top, mat, (Box(edge=0.5, mass=2.0),), ground=Ground(height=-2.0))
    path = write_physics(scene, tmp_path / "p.usda")
    return scene, _open(path)


@pytest.mark.parametrize("model", ["unity", "axial"])
def test_spring_joints_are_distance_joints_with_physx_springs(tmp_path, model):
    scene, stage = _physics(tmp_path, "spring", model)
    top, mat = scene.topology, scene.material
    fixed = scene.fixed
    for i in range(top.n_nodes):
        prim = stage.GetPrimAtPath(f"/World/Nodes/node_{i}")
        assert prim.HasAPI(UsdPhysics.RigidBodyAPI) == (not fixed[i])
        sphere = UsdGeom.Sphere(stage.GetPrimAtPath(f"/World/Nodes/node_{i}/collider"))
        assert sphere.GetRadiusAttr().Get() == pytest.approx(mat.radius(top))
        assert sphere.GetPrim().HasAPI(UsdPhysics.CollisionAPI)
    free = int(np.flatnonzero(~fixed)[0])
    node = stage.GetPrimAtPath(f"/World/Nodes/node_{free}")
    assert UsdPhysics.MassAPI(node).GetMassAttr().Get() == pytest.approx(mat.node_mass)
    assert node.GetAttribute("physxRigidBody:disableGravity").Get() is True
    a, b = top.links.T
    built = np.flatnonzero(~(fixed[a] & fixed[b]))
    joints = [p for p in stage.Traverse() if p.GetPath().pathString.startswith("/World/Links/")]
    assert len(joints) == len(built)
    k, c = mat.link_coefficients(top)
    lo, hi = sm.links.spring_range(mat)
    for j in (built[0], built[-1]):
        joint = UsdPhysics.DistanceJoint(stage.GetPrimAtPath(f"/World/Links/link_{j}"))
        prim = joint.GetPrim()
        assert prim.GetTypeName() == "PhysicsDistanceJoint"
        spring = prim.GetAttribute("physxPhysicsDistanceJoint:springStiffness").Get()
        damper = prim.GetAttribute("physxPhysicsDistanceJoint:springDamping").Get()
        assert (spring, damper) == (pytest.approx(k[j], rel=1e-6), pytest.approx(c[j], rel=1e-6))
        assert prim.GetAttribute("physxPhysicsDistanceJoint:springEnabled").Get() is True
        want = (max(lo, 0), hi) if model == "unity" else (top.rest_length[j],) * 2
        got = (joint.GetMinDistanceAttr().Get(), joint.GetMaxDistanceAttr().Get())
        np.testing.assert_allclose(got, want, rtol=1e-6)
        assert joint.GetBody0Rel().GetTargets()[0] == f"/World/Nodes/node_{a[j]}"
        assert joint.GetBody1Rel().GetTargets()[0] == f"/World/Nodes/node_{b[j]}"
        anchor = top.positions[a[j]] - top.positions[b[j]] if model == "unity" else np.zeros(3)
        np.testing.assert_allclose(np.array(joint.GetLocalPos1Attr().Get()), anchor, atol=1e-6)
        assert joint.GetBreakForceAttr().Get() == 50.0
        assert joint.GetCollisionEnabledAttr().Get() is False
    group = UsdPhysics.CollisionGroup(stage.GetPrimAtPath("/World/NodeColliders"))
    assert group.GetFilteredGroupsRel().GetTargets() == [group.GetPath()]
    members = group.GetCollidersCollectionAPI().GetIncludesRel().GetTargets()
    assert len(members) == top.n_nodes
    cube = stage.GetPrimAtPath("/World/Objects/object_0")
    assert cube.HasAPI(UsdPhysics.RigidBodyAPI)
    assert UsdPhysics.MassAPI(cube).GetMassAttr().Get() == 2.0
    assert stage.GetPrimAtPath("/World/Ground").HasAPI(UsdPhysics.CollisionAPI)
    scene_prim = UsdPhysics.Scene(stage.GetPrimAtPath("/World/PhysicsScene"))
    assert scene_prim.GetGravityMagnitudeAttr().Get() == pytest.approx(9.81)


def test_configurable_joints_are_d6_joints_with_drives_and_limits(tmp_path):
    scene, stage = _physics(tmp_path, "configurable")
    top, mat = scene.topology, scene.material
    k, c = mat.link_coefficients(top)
    ks, cs = mat.angular_coefficients(top)
    j = int(np.flatnonzero(~(scene.fixed[top.links[:, 0]] & scene.fixed[top.links[:, 1]]))[0])
    prim = stage.GetPrimAtPath(f"/World/Links/link_{j}")
    assert prim.GetTypeName() == "PhysicsJoint"
    for axis in ("transX", "transY", "transZ"):
        drive = UsdPhysics.DriveAPI(prim, axis)
        assert drive.GetStiffnessAttr().Get() == pytest.approx(k[j])
        assert drive.GetDampingAttr().Get() == pytest.approx(c[j])
        limit = UsdPhysics.LimitAPI(prim, axis)
        assert (limit.GetLowAttr().Get(), limit.GetHighAttr().Get()) == (-top.spacing, top.spacing)
        stiff = prim.GetAttribute(f"physxLimit:{axis}:stiffness").Get()
        assert stiff == pytest.approx(mat.limit_factor * k[j])
    for axis in ("rotX", "rotY", "rotZ"):  # per degree, as UsdPhysics counts angles
        drive = UsdPhysics.DriveAPI(prim, axis)
        assert drive.GetStiffnessAttr().Get() == pytest.approx(ks * np.pi / 180)
        assert drive.GetDampingAttr().Get() == pytest.approx(cs * np.pi / 180)
    doc = stage.GetRootLayer().documentation
    assert "Not expressed" in doc


@pytest.mark.parametrize(
    "args, needle",
    [
        (["export", "grid", "--cells", "2", "2", "--out", "m.usdz"], "suffix must be one of"),
        (["export", "grid", "--cells", "2", "2", "--usd-physics", "--out", "m.obj"],
         "usd-physics"),
        (["export", "grid", "--cells", "2", "2", "--mujoco-option", "substeps=8", "--out",
          "m.obj"], "mujoco-option"),
        (["simulate", "grid", "--cells", "2", "2", "--out", "no/such/run.usd"], "does not exist"),
        (["grasp", "--usd", "run.txt"], "suffix must be one of"),
        (["simulate", "grid", "--cells", "2", "2", "--fps", "0", "--out", "r.usd"], "fps"),
    ],
)  # fmt: skip
def test_bad_usd_outputs_are_one_line_before_anything_runs(tmp_path, monkeypatch, capsys, args,
                                                           needle):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and needle in err, err
    assert not list(tmp_path.iterdir())  # nothing written
