"""The parallel-jaw gripper: presets, kinematics, and the scripted grasp of a cloth corner held
by contact and friction only, through the engine protocol (on PhysX, the default engine)."""

import json
import math

import numpy as np
import pytest

from springmesh import engines
from springmesh.cli import main
from springmesh.errors import ParameterError, UnsupportedSceneError
from springmesh.gripper import (
    GRIPPERS,
    PRESETS,
    GraspRun,
    Gripper,
    cloth_scene,
    corner_node,
    grasp_sequence,
    hand_pose,
    preset,
    start_grasp,
)
from springmesh.rotations import quat_about
from tests.helpers import PlainSimulation


def test_presets_match_the_data_sheets():
    got = {
        n: (s.stroke_min, s.stroke_max, s.speed_min, s.speed_max, s.force_min, s.force_max)
        for n, s in PRESETS.items()
    }
    assert got == {
        "robotiq-2f85": (0.0, 0.085, 0.020, 0.150, 20.0, 235.0),
        "onrobot-rg2": (0.0, 0.100, 0.055, 0.180, 3.0, 40.0),
        "abb-smart": (0.0, 0.050, 0.005, 0.025, 0.0, 20.0),
        "franka-hand": (0.0, 0.080, 0.010, 0.100, 0.0, 140.0),
    }
    assert tuple(PRESETS) == GRIPPERS
    with pytest.raises(ParameterError, match="gripper"):
        preset("franka")


@pytest.mark.parametrize(
    ("field", "value"), [("opening", 0.09), ("opening", -0.01), ("speed", 0.2), ("speed", 0.01)]
)
def test_commands_outside_the_spec_are_refused(field, value):
    g = Gripper(preset("robotiq-2f85"))
    with pytest.raises(ParameterError, match=rf"invalid {field}=.*robotiq-2f85"):
        g.command(value) if field == "opening" else g.command(0.05, speed=value)


def test_fingers_move_at_the_commanded_speed_and_pads_follow_the_hand():
    spec = PRESETS["abb-smart"]  # the box pads (the model's: tests/test_gripper_models.py)
    yaw = math.radians(30)
    g = Gripper(spec, position=(1.0, 2.0, 0.5), quaternion=quat_about([0, 0, 1], yaw))
    g.command(0.01, speed=0.02)
    for _ in range(50):  # 0.5 s at 20 mm/s: 10 mm of the 40 mm to go
        g.update(0.01)
    assert g.opening == pytest.approx(0.04)
    assert g.moving
    a, b = g.pad_positions()
    assert np.linalg.norm(a - b) == pytest.approx(g.opening + spec.pad_size[0])
    np.testing.assert_allclose((a + b) / 2, [1.0, 2.0, 0.5])
    np.testing.assert_allclose((a - b) / np.linalg.norm(a - b), [math.cos(yaw), math.sin(yaw), 0])
    for _ in range(200):
        g.update(0.01)
    assert g.opening == pytest.approx(0.01) and not g.moving


def test_sequence_phases_and_smooth_hand_path():
    spec = preset("robotiq-2f85")
    phases = grasp_sequence(spec, (0.25, 0.25, 0.0), (0.0, 0.0, 0.0), 0.014, lift=0.1)
    names = [p.name for p in phases]
    assert names == ["open", "approach", "close", "lift", "rotate", "release", "retreat"]
    start = phases[0]
    total = sum(p.duration for p in phases)
    _, p_grasp, _ = hand_pose(phases, sum(p.duration for p in phases[:3]), start)
    np.testing.assert_allclose(p_grasp, [0.25, 0.25, 0.0], atol=1e-12)
    _, p_top, _ = hand_pose(phases, sum(p.duration for p in phases[:5]), start)
    assert p_top[2] == pytest.approx(0.1)
    i, _, _ = hand_pose(phases, total + 1, start)
    assert i == len(phases) - 1
    with pytest.raises(ParameterError, match="grip_width"):
        grasp_sequence(spec, (0, 0, 0), (1, 1, 0), 0.09)


class Held:
    """What the grasp looked like at each step, through the protocol only."""

    def __init__(self) -> None:
        self.heights: list[tuple[str, float]] = []  # (phase, grasped node's height)
        self.pinned = False  # was any node ever pinned
        self.touching: list[bool] = []  # rotate steps: both pads touch the grasped node

    def __call__(self, run: GraspRun) -> None:
        s = run.sim.state()
        self.heights.append((run.phase_name, float(s.node_positions[run.node, 2])))
        self.pinned |= bool(s.node_pinned.any())
        if run.phase_name == "rotate":
            _, touched = run.sim.kinematic_contact_forces()
            self.touching.append(all(run.node in touched[p] for p in run.pads))


def _grasp(name: str, friction: float | None = None, lift: float = 0.1):
    # PhysX averages the two materials' friction: a frictionless grip needs both at 0.
    scene = cloth_scene() if friction is None else cloth_scene(friction=friction)
    spec = preset(name)
    if friction is not None:
        import dataclasses

        spec = dataclasses.replace(spec, pad_friction=friction)
    run = start_grasp(spec, lift, scene=scene)  # engines.build, settled on the ground
    held = Held()
    result = run.run(held)
    return result, run, held


@pytest.mark.parametrize("name", list(PRESETS))
def test_grasp_lifts_the_corner_by_friction_and_opening_drops_it(name):
    result, run, held = _grasp(name)
    sim = run.sim
    top = sim.scene.topology
    assert result.node == corner_node(sim.scene)
    np.testing.assert_allclose(top.positions[result.node], [0.25, 0.25, 0.0])  # the +x+y corner
    assert result.lift_commanded == pytest.approx(0.1)
    assert result.lift_achieved >= 0.8 * result.lift_commanded, result
    assert result.slip < 0.01
    assert result.peak_contact_force > 0.5  # the pads squeeze the node
    # Nothing attaches the cloth to the gripper: no node is ever pinned, the pads are the
    # only kinematic boxes and no object was added; the corner is held by both pads touching it.
    assert not held.pinned
    assert run.pads == [0, 1] and len(sim.kinematic_poses()) == 2 and sim.objects == ()
    assert held.touching and all(held.touching)
    # The pads are where the kinematics put them (to PhysX's float32).
    np.testing.assert_allclose(
        sim.kinematic_poses()[run.pads, :3], run.gripper.pad_positions(), atol=1e-5
    )
    q = sim.kinematic_poses()[run.pads, 3:]  # the pads' orientations (q and -q are one)
    want = run.gripper.pad_poses()[1]
    np.testing.assert_allclose(np.abs(np.sum(q * want, axis=1)), 1.0, atol=1e-5)
    # Lifted while held; back on the ground once the gripper has opened.
    lifted = max(z for phase, z in held.heights if phase == "rotate")
    assert lifted > 0.08
    assert result.released and abs(result.drop_height) < 0.01
    after = [z for phase, z in held.heights if phase == "retreat"]
    assert max(after) < 0.02


def test_grasp_needs_an_engine_with_kinematic_bodies(monkeypatch):
    plain = PlainSimulation(engines.build(cloth_scene()))
    assert isinstance(plain, engines.Simulation)
    assert not isinstance(plain, engines.KinematicBodies)
    with pytest.raises(UnsupportedSceneError, match="kinematic bodies.*'plain'"):
        GraspRun(plain, preset("abb-smart"))
    import springmesh.gripper.script as script

    monkeypatch.setattr(script, "build", lambda *a, **k: plain)
    with pytest.raises(UnsupportedSceneError, match="kinematic bodies"):
        start_grasp(preset("abb-smart"))
    assert plain.time == 0.0  # refused before the cloth was stepped


def test_without_pad_friction_the_corner_slips_out():
    result, *_ = _grasp("robotiq-2f85", friction=0.0)
    assert result.lift_achieved < 0.2 * result.lift_commanded


def test_grasp_command_writes_video_and_json(tmp_path, capsys):
    video, out = tmp_path / "grasp.mp4", tmp_path / "summary.json"
    args = ["grasp", "--gripper", "onrobot-rg2", "--video", str(video), "--out", str(out)]
    code = main([*args, "--fps", "10", "--width", "320", "--height", "240", "--json"])
    stdout, err = capsys.readouterr()
    assert code == 0, err
    d = json.loads(stdout)
    assert d["gripper"] == "onrobot-rg2"
    assert (d["engine"], d["options"]) == (
        "physx",
        {"profile": "accurate", "spring_joint": "distance"},  # its GRASP_OPTIONS
    )
    assert d["grip_force"] == 20.0 and d["grip_force_reached"] is True
    for key in ("lift_commanded", "lift_achieved", "slip", "peak_contact_force"):
        assert isinstance(d[key], float)
    assert d["lift_achieved"] >= 0.8 * d["lift_commanded"]
    assert json.loads(out.read_text())["lift_achieved"] == d["lift_achieved"]
    import imageio.v3 as iio

    frames = iio.imread(video, index=None)
    assert frames.shape[1:] == (240, 320, 3)
    assert len(frames) >= 10 * d["sim_time"] * 0.9
    assert frames.std() > 10  # not a blank video


def test_grasp_command_rejects_bad_input(capsys):
    assert main(["grasp", "--gripper", "franka"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "gripper" in err and "robotiq-2f85" in err
    assert main(["grasp", "--video", "out.avi"]) == 2
    assert "video" in capsys.readouterr().err
    assert main(["grasp", "--engine-option", "profile=fast"]) == 2
    err = capsys.readouterr().err
    assert "profile" in err and "accurate" in err
    assert main(["grasp", "--engine", "no-such-engine"]) == 2
    assert "engine" in capsys.readouterr().err
