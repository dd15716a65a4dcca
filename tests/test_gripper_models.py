"""The real grippers read from their packages: the files' repairs, the finger tables against
the models' own kinematics, the fallback without a package, the listing, the grip force
controller, and a force-held grasp per gripper."""

import json
import logging
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from springmesh.cli import main
from springmesh.errors import ParameterError
from springmesh.gripper import GRIPPERS, PRESETS, Gripper, cloth_scene, models, preset, start_grasp
from springmesh.gripper import spec as spec_module

MODELLED = [n for n in models.MODELS if models.MODELS[n].source.locate() is not None]
needs_models = pytest.mark.skipif(
    len(MODELLED) < len(models.MODELS), reason="the grippers extra is not installed"
)


# -- the files, repaired ------------------------------------------------------------------


def test_a_mesh_named_twice_or_absent_is_dropped_and_paths_become_absolute(tmp_path):
    (tmp_path / "a.stl").write_bytes(b"")
    (tmp_path / "b.stl").write_bytes(b"")
    root = ET.fromstring(
        '<mujoco><asset><mesh name="m" file="a.stl"/><mesh name="m" file="b.stl"/>'
        '<mesh name="gone" file="missing.stl"/></asset></mujoco>'
    )
    done = models.drop_duplicate_and_missing_meshes(root, tmp_path)
    meshes = root.findall("asset/mesh")
    assert [(m.get("name"), m.get("file")) for m in meshes] == [("m", str(tmp_path / "a.stl"))]
    assert len(done) == 2 and "a second" in done[0] and "absent" in done[1]


def test_angles_are_read_as_radians_as_robosuite_does():
    root = ET.fromstring('<mujoco><compiler angle="degree"/></mujoco>')
    models.radian_angles(root)
    assert root.find("compiler").get("angle") == "radian"
    bare = ET.fromstring("<mujoco><worldbody/></mujoco>")
    models.radian_angles(bare)
    assert bare[0].tag == "compiler" and bare[0].get("angle") == "radian"


# -- the finger tables against the models' own kinematics --------------------------------


@needs_models
@pytest.mark.parametrize("name", MODELLED)
def test_the_table_gives_the_models_own_pad_poses_between_its_samples(name):
    """Drive values off the table's samples, through MuJoCo's forward kinematics of the file
    itself: the interpolated pads are within 0.05 mm and 0.05 degrees of the model's."""
    import mujoco

    defn, loaded = models.MODELS[name], models.read(name)
    m = loaded.mj_model
    d = mujoco.MjData(m)
    origin, axes = loaded.frame
    table = loaded.table
    rng = np.random.default_rng(3)
    shapes = models.pad_shapes(m, defn)
    for s in rng.uniform(*defn.drive, size=12):
        models.set_drive(m, d, defn, s)
        pos, rot, half = models.pad_geometry(d, shapes)
        opening = models._opening(pos, rot, half, axes[:, 0])
        want_p = (pos - origin) @ axes
        got_p, got_q = table.pads(opening)
        np.testing.assert_allclose(got_p, want_p, atol=5e-5)
        want_r = axes.T @ rot
        got_r = np.array([_matrix(q) for q in got_q])
        cos = (np.trace(got_r.transpose(0, 2, 1) @ want_r, axis1=1, axis2=2) - 1) / 2
        angle = np.degrees(np.arccos(np.clip(cos, -1, 1)))
        assert angle.max() < 0.05
        assert table.drive_at(opening) == pytest.approx(s, abs=0.01 * defn.drive[1])


def _matrix(q):
    from springmesh.rotations import quat_to_matrix

    return quat_to_matrix(q)[0]


@needs_models
def test_the_models_strokes_and_pads_are_the_real_grippers():
    robotiq, franka, abb = preset("robotiq-2f85"), preset("franka-hand"), preset("abb-smart")
    assert robotiq.stroke_max == pytest.approx(0.085, abs=0.001)  # data sheet: 85 mm
    assert franka.stroke_max == pytest.approx(0.080, abs=0.0015)  # 80 mm
    assert abb.stroke_max == pytest.approx(0.050, abs=0.0005)  # 50 mm
    for spec in (robotiq, franka, abb):
        assert models.hinge_degrees(spec.table) < 0.01  # parallel jaws: the pads never turn
        p0, _ = spec.table.pads(spec.stroke_min)
        assert np.linalg.norm(p0.mean(axis=0)) < 1e-3  # the TCP is the closed pads' midpoint
    np.testing.assert_allclose(robotiq.table.pad_half[0], [0.010, 0.001, 0.01675])
    np.testing.assert_allclose(franka.table.pad_half[0], [0.008, 0.004, 0.008])
    assert franka.pad_friction == 2.0  # the model's pads, not the box preset's
    # The 2F-85's linkage lifts its pads toward the palm as it opens (they swing on an arc);
    # prismatic fingers stay level.
    rise = robotiq.table.pads(robotiq.stroke_max)[0][0, 2]
    assert 0.010 < rise < 0.018
    assert abs(franka.table.pads(franka.stroke_max)[0][0, 2]) < 1e-9
    assert robotiq.model.license == "MIT" and abb.model.license == "BSD-2-Clause"
    assert any("radian" in r for r in robotiq.model.repairs)
    assert abb.model.fitted and "bounding box" in abb.note


def test_box_presets_keep_their_formula():
    spec = PRESETS["onrobot-rg2"]
    for o in (0.0, 0.03, 0.1):
        p, q = spec.table.pads(o)
        np.testing.assert_allclose(p[:, 0], [o / 2 + 0.005, -o / 2 - 0.005])
        np.testing.assert_allclose(q, [[1, 0, 0, 0]] * 2)
    assert preset("onrobot-rg2") is preset("onrobot-rg2")  # read once per process


# -- without the package ------------------------------------------------------------------


def test_without_its_package_a_gripper_falls_back_to_its_box_preset_and_says_so(
    monkeypatch, caplog
):
    monkeypatch.setattr(models.Source, "locate", lambda self: None)
    spec_module.preset.cache_clear()
    models.read.cache_clear()
    try:
        with caplog.at_level(logging.WARNING, logger="springmesh"):
            spec = preset("robotiq-2f85")
        assert spec.fingers is None and spec.model is None
        assert (spec.stroke_min, spec.stroke_max) == (0.0, 0.085)
        assert "robosuite is not installed" in spec.note
        notes = [r.getMessage() for r in caplog.records]
        assert len(notes) == 1 and notes[0].count("\n") == 0 and "box-pad preset" in notes[0]
        run = start_grasp(spec, engine="msd", scene=cloth_scene((6, 6), (0.3, 0.3)))
        assert run.run().lift_achieved > 0.09  # the preset still grasps
    finally:
        spec_module.preset.cache_clear()
        models.read.cache_clear()


# -- the listing ---------------------------------------------------------------------------


@needs_models
def test_grippers_lists_each_ones_source_license_stroke_speed_and_pads(capsys):
    assert main(["grippers", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in rows] == list(GRIPPERS)
    by = {r["name"]: r for r in rows}
    assert by["robotiq-2f85"]["source"].endswith("robotiq_gripper_85.xml")
    assert by["robotiq-2f85"]["package"] == "robosuite" and by["robotiq-2f85"]["version"]
    assert (
        by["abb-smart"]["package"] == "rtb-data"
        and by["abb-smart"]["pads"] == "convex meshes / fitted boxes"
    )
    assert "source" not in by["onrobot-rg2"] and "no package" in by["onrobot-rg2"]["note"]
    for r in rows:
        assert r["stroke"][1] > r["stroke"][0] >= 0 and r["force"][1] > 0
        assert len(r["pad_half_size"]) == 3
    assert main(["grippers"]) == 0
    table = capsys.readouterr().out
    assert "panda_gripper.xml" in table and "BSD-2-Clause" in table


# -- the grip force controller ------------------------------------------------------------


@pytest.mark.parametrize("stiffness", [2e3, 2e4, 2e6])  # [N/m]
def test_the_fingers_close_to_the_grip_force_on_any_contact_stiffness(stiffness):
    """A node of 20 mm between the pads, pushing back k * (20 mm - opening): the fingers
    close at speed until they touch, then hold the commanded force, whatever k is."""
    spec = PRESETS["robotiq-2f85"]
    g = Gripper(spec, opening=0.05, speed=0.05)
    g.command(spec.stroke_min, force=30.0)
    squeeze, openings = 0.0, []
    for _ in range(400):
        g.update(0.01, squeeze)
        openings.append(g.opening)
        squeeze = stiffness * max(0.0, 0.02 - g.opening)
    steps = np.abs(np.diff(openings))
    assert steps.max() <= 0.05 * 0.01 + 1e-12  # never faster than the finger speed
    assert squeeze == pytest.approx(30.0, rel=1e-3)
    assert 0.02 - 30.0 / stiffness == pytest.approx(g.opening, rel=1e-3)


def test_a_grip_force_outside_the_data_sheet_is_refused(capsys):
    g = Gripper(PRESETS["robotiq-2f85"])
    with pytest.raises(ParameterError, match=r"grip_force=10.*20.0\.\.235.0 N"):
        g.command(0.0, force=10.0)
    assert main(["grasp", "--gripper", "abb-smart", "--grip-force", "25"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "grip_force" in err and "abb-smart" in err


# -- force-held grasps -----------------------------------------------------------------------


@pytest.mark.parametrize("name", list(GRIPPERS))
def test_each_gripper_lifts_a_small_cloth_on_msd_holding_its_grip_force(name):
    spec = preset(name)
    run = start_grasp(spec, 0.08, engine="msd", scene=cloth_scene((6, 6), (0.3, 0.3)))
    r = run.run()
    assert r.grip_force == spec.default_force == 20.0
    assert r.grip_force_reached and r.hold_grip_force == pytest.approx(20.0, rel=0.02)
    assert r.lift_achieved >= 0.95 * r.lift_commanded, r
    assert r.slip < 0.001, r
    assert r.released


def test_physx_pgs_cannot_squeeze_a_node_that_hard_and_the_result_says_so():
    """Between two kinematic pads PGS 6/1 pushes the 10 g node out before 20 N (the reason
    PhysX's GRASP_OPTIONS take TGS): the grasp reports the force as not reached."""
    scene = cloth_scene((6, 6), (0.3, 0.3))
    run = start_grasp(preset("onrobot-rg2"), 0.08, engine="physx", options={"profile": "unity"},
                      scene=scene)  # fmt: skip
    r = run.run()
    assert r.grip_force_reached is False
    assert r.hold_grip_force < 10.0


# -- the model simulated whole (MuJoCo) and exported beside the material ----------------------


def _pad_centres(m, d, name: str, prefix: str) -> np.ndarray:
    """(2, 3) world centres of a model's pads in a compiled model holding it under ``prefix``."""
    import mujoco

    defn = models.MODELS[name]
    mujoco.mj_kinematics(m, d)
    if not defn.fitted:
        return np.array([d.geom_xpos[m.geom(prefix + p).id] for p in defn.pads])
    shapes = models.pad_shapes(models.read(name).mj_model, defn)  # centres in the bodies
    return np.array([
        d.xpos[m.body(prefix + p).id] + d.xmat[m.body(prefix + p).id].reshape(3, 3) @ c
        for p, (_, _, c, _) in zip(defn.pads, shapes, strict=True)
    ])  # fmt: skip


@needs_models
@pytest.mark.parametrize("name", MODELLED)
def test_the_model_simulated_whole_puts_its_pads_where_the_table_does(name):
    """On its own joints in MuJoCo (KinematicModels), turned and moved, the model's pads are
    the finger table's to 1 micron at every opening; each pad's body presses for its side."""
    from springmesh.engines import build

    spec = preset(name)
    a = spec.articulation
    sim = build(cloth_scene((2, 2), (0.1, 0.1)), "mujoco")
    hand = Gripper(spec, (0.3, -0.2, 0.4), (0.9, 0.1, -0.2, 0.3), spec.stroke_max)
    i = sim.add_kinematic_model(a.text, *hand.model_pose(), a.sides, "gripper")
    for opening in np.linspace(spec.stroke_max, spec.stroke_min, 4):
        hand.opening = opening
        sim.set_kinematic_model_target(i, *hand.model_pose())
        sim.step(1)
        got = _pad_centres(sim.model, sim.data, name, "gripper_0/")
        np.testing.assert_allclose(got, hand.pad_positions(), atol=1e-6)
    defn = models.MODELS[name]
    m = models.read(name).mj_model
    for pad, side in zip(defn.pads, a.sides, strict=True):
        body = m.body(pad).name if defn.fitted else m.body(m.geom(pad).bodyid[0]).name
        assert body in side


@needs_models
def test_the_franka_hand_whole_reaches_the_grip_force_its_pad_boxes_do_not_on_mujoco():
    """Its 16 mm pad boxes alone held 7.8 N of 20 on MuJoCo (docs/grippers.md); the whole
    model's finger surfaces share the squeeze and the grip force is reached."""
    scene = cloth_scene((6, 6), (0.3, 0.3))
    run = start_grasp(preset("franka-hand"), 0.08, engine="mujoco", scene=scene)
    assert run.model is not None and run.pads == []  # the default on MuJoCo: whole
    r = run.run()
    assert r.grip_force_reached and r.hold_grip_force == pytest.approx(20.0, rel=0.05), r
    assert r.lift_achieved >= 0.9 * r.lift_commanded, r
    assert r.released


def test_the_whole_model_needs_an_engine_that_simulates_one(capsys):
    assert main(["grasp", "--gripper", "franka-hand", "--engine", "physx", "--whole-model"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "whole_model" in err and "mujoco" in err


@needs_models
@pytest.mark.parametrize("name", MODELLED)
def test_the_exported_gripper_opens_and_closes_on_its_own_actuators(name, tmp_path):
    """`export --gripper`: the model beside the cloth, starting open above the corner
    (keyframe grasp_start); its own actuators (couplers as joint equalities) close it."""
    import mujoco

    out = tmp_path / "cloth.xml"
    cloth = [
        "grid",
        "--cells",
        "6",
        "6",
        "--size",
        "0.3",
        "0.3",
        "--joint",
        "configurable",
        "--k",
        "50",
        "--node-mass",
        "0.01",
        "--radius",
        "0.01",
        "--fixed",
        "none",
        "--node-gravity",
        "--ground",
        "-0.01",
    ]  # the grasp's cloth (cloth_scene)
    assert main(["export", *cloth, "--out", str(out), "--gripper", name]) == 0
    m = mujoco.MjModel.from_xml_path(str(out))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("grasp_start").id)
    spec = preset(name)
    apart = lambda o: np.linalg.norm(np.subtract(*spec.table.pads(o)[0]))  # noqa: E731
    gap = np.linalg.norm(np.subtract(*_pad_centres(m, d, name, "gripper/")))
    assert gap == pytest.approx(apart(spec.stroke_max), abs=1e-6)  # open, as the table says
    assert not any(m.tendon(t).name.startswith("gripper/") for t in range(m.ntendon))
    assert m.nmocap == 1 and m.nu >= 1
    a = spec.articulation
    closed = a.joints(spec.table.drive_at(spec.stroke_min))
    for i in range(m.nu):
        d.ctrl[i] = closed[m.joint(m.actuator_trnid[i, 0]).name.removeprefix("gripper/")]
    mujoco.mj_step(m, d, nstep=int(3.0 / m.opt.timestep))
    assert np.isfinite(d.qpos).all()
    gap = np.linalg.norm(np.subtract(*_pad_centres(m, d, name, "gripper/")))
    # closed, but for what lies between: the cloth's corner node (2 r = 10 mm)
    assert gap < apart(spec.stroke_min) + 0.2 * (apart(spec.stroke_max) - apart(spec.stroke_min))


def test_a_gripper_without_a_model_is_refused_for_export_by_name(capsys, tmp_path):
    out = tmp_path / "c.xml"
    assert main(["export", "--preset", "cloth", "--out", str(out), "--gripper", "onrobot-rg2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "onrobot-rg2" in err and "no model" in err
    assert not out.exists()


@needs_models
def test_the_smartgripper_pads_are_its_finger_meshes_where_an_engine_has_meshes():
    """Its fingers are meshes only: on PhysX each pad is the convex hull of the finger's
    collision mesh, whose bounding box is the fitted box msd uses; both hold the cloth."""
    spec = preset("abb-smart")
    for v, half in zip(spec.pad_meshes, spec.table.pad_half, strict=True):
        np.testing.assert_allclose(v.max(axis=0), half, atol=1e-9)
        np.testing.assert_allclose(v.min(axis=0), -half, atol=1e-9)
    scene = cloth_scene((6, 6), (0.3, 0.3))
    for engine, fingers in (("physx", "pad meshes"), ("msd", "pad boxes")):
        r = start_grasp(spec, 0.08, engine=engine, scene=scene).run()
        assert r.fingers == fingers and r.to_dict()["fingers"] == fingers
        assert r.grip_force_reached and r.lift_achieved >= 0.95 * r.lift_commanded, r
        assert r.slip < 0.001, r
