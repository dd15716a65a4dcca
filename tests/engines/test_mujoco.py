"""The mujoco engine beyond the contract: the oracle on small meshes, the tolerance dead band,
the MJCF it writes (round trip, names, attach), and what it says when it cannot be trusted."""

import numpy as np
import pytest

import springmesh as sm
from springmesh import engines, oracle
from springmesh.cli import main
from springmesh.errors import SimulationError, UnsupportedSceneError
from springmesh.experiment import run_scene
from springmesh.rest import RestCriterion, run_until_rest
from springmesh.scene import Box, Ground, Scene
from tests.helpers import vertical_chain

mujoco = pytest.importorskip("mujoco")
from springmesh.engines.mujoco import mjcf  # noqa: E402


@pytest.mark.parametrize("cells, mass", [(5, 1.0), (5, 10.0), (10, 1.0), (10, 10.0)])
def test_axial_spring_bed_rests_on_the_oracle(cells, mass):
    # The case: 20 m meshes of 5-20 cells under a 4 m cube (20 cells: docs/mujoco.md).
    scene = Scene(
        sm.grid((cells, cells), size=(20, 20)),
        sm.Material(spring_model="axial", freeze_rotation=True),
        (Box(edge=4, mass=mass),),
    )
    result, _ = run_scene(scene, "mujoco", None, RestCriterion())
    assert result.settled, result.reason
    assert result.d_mean == pytest.approx(oracle.solve(scene).d_mean, rel=0.02)
    assert result.contact_force == pytest.approx(mass * 9.81, rel=0.02)


@pytest.mark.parametrize("stretch, force", [(0.02, False), (0.04, True)])
def test_a_link_stretched_less_than_the_tolerance_carries_no_force(stretch, force):
    # Unity's Spring Joint, tolerance 0.025 m: a node pulled by less than k * tolerance
    # moves freely by up to the tolerance; a larger pull meets k (d - tolerance).
    mat = sm.Material(
        k=50.0, c=2.0, node_mass=0.1, tolerance=0.025, collider_radius=0.2,
        freeze_rotation=True,
    )  # fmt: skip
    sim = engines.build(Scene(vertical_chain(2), mat, gravity=0.0), "mujoco")
    pull = 50.0 * stretch
    sim.set_node_forces(np.array([[0, 0, 0], [0, 0, -pull]]))
    if not force:  # less than the tolerance: the pull meets no spring and keeps accelerating
        sim.step(10)  # 0.1 s: 1/2 a t^2 = 0.05 m at a = 10 m/s^2, past the band's 0.025 m
        z = sim.state().node_positions[1, 2]
        assert z < -1.0 - 0.025 + 1e-3  # it crossed the band before any spring acted
        return
    run_until_rest(sim, RestCriterion(max_time=30))
    z = sim.state().node_positions[1, 2]
    assert z == pytest.approx(-1.0 - 0.025 - pull / 50.0, abs=1e-4)


def test_a_link_inside_its_dead_band_is_not_damped():
    # Unity's Spring Joint damps only where its spring acts. With c = 100 on a 0.01 kg node
    # an always-on damper would let it creep at m g / c = 1 mm/s; undamped, it falls through
    # the 0.025 m band in 0.07 s and rests at the band plus m g / k.
    mat = sm.Material(
        k=1000.0, c=100.0, node_mass=0.01, tolerance=0.025, collider_radius=0.2,
        node_gravity=True, freeze_rotation=True,
    )  # fmt: skip
    sim = engines.build(Scene(vertical_chain(2), mat), "mujoco")
    sim.step(30)
    z = sim.state().node_positions[1, 2]
    assert z == pytest.approx(-1.0 - 0.025 - 0.01 * 9.81 / 1000.0, abs=5e-4)


def _scene(joint="spring", model="unity", cells=(3, 2), **extra):
    top = sm.grid(cells, size=(3.0, 2.0))
    mat = sm.Material(joint=joint, spring_model=model, k=12.0, c=1.5, **extra)
    return Scene(top, mat, (Box(edge=0.5, mass=2.0),), ground=Ground(height=-2.0))


@pytest.mark.parametrize(
    "joint, model", [("spring", "axial"), ("spring", "unity"), ("configurable", "unity")]
)
def test_mjcf_round_trip_keeps_counts_names_and_coefficients(tmp_path, joint, model):
    scene = _scene(joint, model)
    top = scene.topology
    out = tmp_path / "material.xml"
    args = ["export", "grid", "--cells", "3", "2", "--size", "3", "2", "--joint", joint]
    args += ["--spring-model", model, "--k", "12", "--c", "1.5", "--cube-mass", "2"]
    args += ["--cube-edge", "0.5", "--ground", "-2", "--out", str(out)]
    assert main(args) == 0
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.nbody == 1 + top.n_nodes + 1  # world, nodes, the cube
    assert m.ngeom == top.n_nodes + 2  # node spheres, the cube, the ground
    built = mjcf.built_links(scene)
    k, c = scene.material.link_coefficients(top)
    banded = joint == "spring" and model == "unity"  # the damper on a tendon of its own
    for j in (built[0], built[-1]):  # links are named by their topology index
        t = m.tendon(f"link_{j}")
        damper = m.tendon(f"link_{j}{mjcf.DAMPER_TENDON}") if banded else t
        assert m.tendon_stiffness[t.id] == pytest.approx(k[j])
        assert m.tendon_damping[damper.id] == pytest.approx(c[j])
        assert m.tendon_stiffness[damper.id] == (0.0 if banded else pytest.approx(k[j]))
        assert m.tendon_damping[t.id] == (0.0 if banded else pytest.approx(c[j]))
    assert m.body(f"node_{top.n_nodes - 1}").id == top.n_nodes
    rotating = joint == "configurable"
    # spring (and a unity one's damper); or drive, limit, three angular drives
    per_link = (2 if banded else 1) if not rotating else 1 + 1 + 3
    assert m.ntendon == per_link * len(built)
    free = int((~scene.fixed).sum())
    assert m.nv == free * (6 if rotating else 3) + 6
    if model == "unity" and joint == "spring":
        lo, hi = sm.links.spring_range(scene.material)
        np.testing.assert_allclose(m.tendon_lengthspring[0], [lo, hi])
    # The file is the engine's model: the same numbers of everything.
    sim = engines.build(scene, "mujoco")
    assert (sim.model.nbody, sim.model.ntendon) == (m.nbody, m.ntendon)


def test_the_material_attaches_into_an_existing_model_at_a_pose():
    host = mujoco.MjSpec.from_string(
        '<mujoco><option timestep="0.0025"/><worldbody>'
        '<geom name="floor" type="plane" size="5 5 0.1"/>'
        '<body name="arm" pos="2 0 1"><freejoint/><geom type="box" size="0.1 0.1 0.1"/></body>'
        "</worldbody></mujoco>"
    )
    scene = _scene("spring", "axial")
    with pytest.warns(UserWarning, match="integrator Euler -> implicitfast"):
        mjcf.attach(host, scene, position=(0.0, 0.0, 1.0), prefix="cloth/")
    m = host.compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    top = scene.topology
    i = int(np.flatnonzero(scene.fixed)[0])
    np.testing.assert_allclose(d.xpos[m.body(f"cloth/node_{i}").id], top.positions[i] + [0, 0, 1])
    assert m.body("arm").id > 0 and m.tendon(f"cloth/link_{mjcf.built_links(scene)[0]}")
    mujoco.mj_step(m, d, 100)
    assert np.isfinite(d.qpos).all()


def test_a_blow_up_is_caught_though_mujoco_resets_itself():
    top = sm.grid((4, 4))
    sim = engines.build(Scene(top, sm.Material(spring_model="axial")), "mujoco")
    f = np.zeros((top.n_nodes, 3))
    f[6] = [0, 0, 1e30]
    sim.set_node_forces(f)
    sim.step(2)
    assert np.isnan(sim.state().node_positions).all()
    with pytest.raises(SimulationError, match="blew up"):
        run_until_rest(sim, RestCriterion(max_time=1))


def test_stiff_links_are_flagged_and_bounciness_refused():
    scene = Scene(sm.grid((2, 2)), sm.Material(k=1e5))
    sim = engines.build(scene, "mujoco")
    assert sim.diagnostics.warnings and "explicitly" in sim.diagnostics.warnings[0]
    with pytest.raises(UnsupportedSceneError, match="bounciness"):
        engines.build(Scene(sm.grid((2, 2)), sm.Material(bounciness=0.5)), "mujoco")


def test_grasp_lifts_the_corner_by_friction():
    # Under the engine's GRASP_OPTIONS (8 substeps, stiffer contacts, a noslip pass): at its
    # defaults the cloth's rotating nodes blow up, and MuJoCo's default contacts creep.
    from springmesh.engines.mujoco import GRASP_OPTIONS
    from springmesh.gripper import preset
    from springmesh.gripper.script import grasp_options, start_grasp

    assert grasp_options("mujoco") == GRASP_OPTIONS and grasp_options("msd") == {}
    assert grasp_options("mujoco", {"substeps": 16})["substeps"] == 16  # the user's win
    run = start_grasp(preset("robotiq-2f85"), 0.1, engine="mujoco")
    assert run.sim.options.substeps == GRASP_OPTIONS["substeps"]
    result = run.run()
    assert result.lift_achieved >= 0.9 * result.lift_commanded, result
    assert result.slip < 0.01, result  # lifted by the pads, not thrown up
    assert result.released


@pytest.mark.parametrize("theta", [(0.0, 0.0, 0.0), (0.02, -0.01, 0.03), (0.0, 0.05, 0.0)])
def test_configurable_joint_tendons_store_the_drives_energy(theta):
    # The linear drive's zero-length tendon and the three hinge-angle tendons: the law's
    # 1/2 k |e|^2 + 1/2 k_s |theta|^2 (links.models), the angular part to second order.
    from scipy.spatial.transform import Rotation

    mat = sm.Material(joint="configurable", k=40.0, c=1.0, collider_radius=0.3)
    scene = Scene(vertical_chain(2), mat, gravity=0.0)
    sim = engines.build(scene, "mujoco")
    m, d = sim.model, sim.data
    turn = Rotation.from_rotvec(theta)
    e = np.array([0.01, -0.02, 0.015])
    q = sim._q_node[1]  # node 1 (the parent of the one link) moved by e and turned by theta
    d.qpos[q[:3]] = e
    d.qpos[q[3:]] = turn.as_euler("XZY")
    mujoco.mj_forward(m, d)
    drives = [m.tendon(name).id for name in ("link_0", "link_0_rx", "link_0_ry", "link_0_rz")]
    energy = 0.5 * np.sum(m.tendon_stiffness[drives] * d.ten_length[drives] ** 2)
    top = scene.topology
    pos = top.positions.copy()
    pos[1] += e
    quats = np.array([[1.0, 0, 0, 0], turn.as_quat(scalar_first=True)])
    np.testing.assert_allclose(sim._node_quats(), quats, atol=1e-12)
    # the link model's: the linear drive and the angular drive on theta = log(R_a R_b^T)
    want = sm.links.model(top, mat).terms(pos, quats, hessian=False).energy.sum()
    assert energy == pytest.approx(want, rel=2e-3, abs=1e-12)


def test_a_rotating_node_stiff_against_its_anchors_is_flagged():
    # The grasp's cloth (1 cm colliders on a 5 cm spacing): its parent nodes turn against
    # anchors five radii away, too stiff for MuJoCo's explicit springs at 4 substeps.
    from springmesh.gripper.scenes import cloth_scene

    warned = engines.build(cloth_scene(), "mujoco").diagnostics.warnings
    assert any("anchors" in w for w in warned)
    scene = Scene(sm.grid((10, 10), size=(4, 4)), sm.Material(joint="configurable"))
    assert engines.build(scene, "mujoco").diagnostics.warnings == ()
    frozen = cloth_scene()
    frozen = Scene(frozen.topology, frozen.material.replace(freeze_rotation=True))
    assert engines.build(frozen, "mujoco").diagnostics.warnings == ()


def test_the_docs_attach_example_runs_as_written_on_a_host_at_mujocos_defaults(
    tmp_path, monkeypatch
):
    # A new user's first hour: copied as written, the example diverged at 0.044 s under the
    # host's Euler at 2 ms, and MuJoCo reset silently (the clock read 0.032 s after 500 steps).
    import re
    from pathlib import Path

    text = (Path(__file__).parents[2] / "docs" / "mujoco.md").read_text()
    part = text[text.index("### Into an existing model") :]
    code = re.search(r"```python\n(.*?)```", part, re.S).group(1)
    (tmp_path / "robot.xml").write_text(
        '<mujoco><worldbody><geom name="floor" type="plane" size="2 2 0.1"/>'
        '<body name="arm" pos="0 0 1.5"><joint type="hinge"/><geom type="capsule" '
        'size="0.03 0.2"/></body></worldbody></mujoco>'
    )
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    with pytest.warns(UserWarning, match="integrator Euler -> implicitfast"):
        exec(compile(code, "docs/mujoco.md", "exec"), scope)
    model, data = scope["model"], scope["data"]
    # The host's 2 ms is finer than the material's 2.5 ms, so it stays.
    assert model.opt.timestep == 0.002 and data.time == pytest.approx(1.0)
    assert data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0
    assert np.isfinite(data.qpos).all()


def test_attach_keeps_a_host_that_already_steps_finely_and_implicitly():
    import warnings

    host = mujoco.MjSpec.from_string(
        '<mujoco><option timestep="0.001" integrator="implicit"/><worldbody/></mujoco>'
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing to say
        mjcf.attach(host, _scene("spring", "axial"))
    assert host.option.timestep == 0.001 and host.option.integrator == 2
    plain = mujoco.MjSpec.from_string("<mujoco><worldbody/></mujoco>")
    mjcf.attach(plain, _scene("spring", "axial"), carry_option=False)
    assert plain.option.timestep == 0.002  # MuJoCo's default, kept as asked


def test_the_tendons_are_hidden_from_rendering_by_default():
    # 7.8k tendons of a 20 x 20 cloth filled mujoco.Renderer's geom buffer.
    scene = Scene(sm.grid((20, 20), size=(0.4, 0.4)), sm.Material(joint="configurable", k=50))
    m = mujoco.MjModel.from_xml_string(mjcf.scene_xml(scene))
    assert m.ntendon > 7000 and set(m.tendon_group) == {3} and set(m.site_group) == {3}
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    scn = mujoco.MjvScene(m, maxgeom=10000)
    mujoco.mjv_updateScene(
        m, d, mujoco.MjvOption(), None, mujoco.MjvCamera(), mujoco.mjtCatBit.mjCAT_ALL, scn
    )
    assert scn.ngeom == scene.topology.n_nodes  # the node spheres alone: no tendons, sites


def test_a_soft_limit_that_acts_is_flagged_by_name():
    # MuJoCo's CJ soft limit is radial and undamped where the law's is per axis and damped:
    # where it acts, the diagnostics say so (the contract's link-by-link test measures it).
    top = sm.grid((4, 4), size=(2, 2))
    for limit, flagged in ((0.0015, True), (None, False)):
        mat = sm.Material(k=50.0, c=2.0, node_gravity=True, node_mass=0.05,
                          joint="configurable", linear_limit=limit)  # fmt: skip
        sim = engines.build(Scene(top, mat), "mujoco")
        sim.step(15)
        said = [w for w in sim.diagnostics.warnings if "soft linear limit" in w]
        assert bool(said) == flagged
        assert not said or ("radial" in said[0] and "per axis" in said[0])


# -- kinematic models (a gripper's own MJCF, moved whole) -----------------------------------

_JAW = """<mujoco><worldbody><body name="base">
  <geom type="box" size="0.05 0.05 0.01" mass="0.2"/>
  <body name="jaw" pos="0 0 -0.05"><joint name="slide" type="slide" axis="1 0 0"
      range="0 0.01" damping="50" frictionloss="2"/>
    <geom name="pad" type="box" size="0.01 0.02 0.02" mass="0.01"/></body>
</body></worldbody>
<actuator><position joint="slide" kp="100"/></actuator></mujoco>"""


def _jaw_sim():
    scene = Scene(sm.grid((2, 2), size=(0.2, 0.2)), sm.Material(collider_radius=0.01))
    return engines.build(scene, "mujoco")


def test_a_kinematic_model_reaches_its_targets_exactly_and_feels_its_contacts():
    """The root and every joint where they were told after each step, whatever the model's
    own actuators, limits, damping and friction loss (taken out); the pad's contact with a
    fixed node read back on its group."""
    from springmesh.engines import KinematicModels

    sim = _jaw_sim()
    assert isinstance(sim, KinematicModels)
    node = sim.state().node_positions[0]  # a fixed corner node (r = 1 cm)
    i = sim.add_kinematic_model(_JAW, node + [0.3, 0, 0.05], (1, 0, 0, 0), {}, [["jaw"]], "jaw")
    km = sim._models[i]
    # past the model's own joint range (0.01): the engine imposes the value, not the model
    for x, slide in ((0.15, 0.02), (0.0, 0.03)):
        sim.set_kinematic_model_target(i, node + [x, 0, 0.05], (1, 0, 0, 0), {"slide": slide})
        sim.step(3)
        d = sim.data
        np.testing.assert_allclose(d.qpos[km.q_root : km.q_root + 3], node + [x, 0, 0.05])
        assert d.qpos[km.q_joint[0]] == pytest.approx(slide)
    # the pad (at x + slide, 2 cm wide) pressed 5 mm into the fixed node's sphere from +x
    pad_half = 0.01
    sim.set_kinematic_model_target(
        i, node + [0.01 + pad_half - 0.005 - 0.03, 0, 0.05], (1, 0, 0, 0), {"slide": 0.03}
    )
    sim.step(2)
    forces, touched = sim.kinematic_model_forces(i)
    assert forces.shape == (1, 3) and forces[0, 0] > 1.0  # pushed back along +x
    assert touched == [{0}]
    assert sim.model.nu == 0 and sim.model.neq == 0  # its actuator taken out


def test_a_kinematic_model_refuses_what_it_cannot_drive_by_name():
    from springmesh.errors import ParameterError

    sim = _jaw_sim()
    with pytest.raises(ParameterError, match="joint.*slide"):
        sim.add_kinematic_model(_JAW, (0, 0, 1), (1, 0, 0, 0), {"elbow": 0.1}, [["jaw"]])
    with pytest.raises(ParameterError, match="groups"):
        sim.add_kinematic_model(_JAW, (0, 0, 1), (1, 0, 0, 0), {}, [["finger"]])
    with pytest.raises(ParameterError, match="model"):
        sim.add_kinematic_model("<not a model/>", (0, 0, 1), (1, 0, 0, 0), {}, [])
    ball = _JAW.replace('type="slide" axis="1 0 0"', 'type="ball"').replace(
        '<actuator><position joint="slide" kp="100"/></actuator>', ""
    )
    with pytest.raises(UnsupportedSceneError, match="hinge or a slide"):
        sim.add_kinematic_model(ball, (0, 0, 1), (1, 0, 0, 0), {}, [["jaw"]])
    assert sim._models == []  # nothing half-added
    i = sim.add_kinematic_model(_JAW, (0, 0, 1), (1, 0, 0, 0), {}, [["jaw"]])
    with pytest.raises(ParameterError, match="kinematic model"):
        sim.set_kinematic_model_target(i + 1, (0, 0, 1), (1, 0, 0, 0), {})
