"""The paper's model realised in PhysX (SAPIEN): what is particular to this engine (the
contract every engine passes is tests/engines/). Small meshes, each test a few seconds."""

import numpy as np
import pytest

import springmesh as sm
from springmesh import measure
from springmesh.engines import build
from springmesh.experiment import run_scene
from springmesh.rest import RestCriterion, run_until_rest
from springmesh.scene import Box, Ground, Scene, Sphere

JOINT_OPTIONS = {
    "spring-unity": dict(joint="spring", spring_model="unity"),
    "sj-bed": dict(joint="spring", spring_model="unity", freeze_rotation=True),
    "spring-axial": dict(joint="spring", spring_model="axial"),
    "configurable": dict(joint="configurable"),
}
JOINTS = [pytest.param(v, id=k) for k, v in JOINT_OPTIONS.items()]
TOPOLOGIES = {
    "grid": lambda: sm.grid((6, 6)),
    "grid4": lambda: sm.grid((6, 6), connectivity=4),
    "beehive": lambda: sm.beehive((8, 12)),
    "multilayer": lambda: sm.multilayer((5, 5), layers=2),
    "multilayer-beehive": lambda: sm.multilayer((6, 8), layers=2, base="beehive"),
}


@pytest.mark.parametrize("joint", JOINTS)
def test_nothing_moves_without_load_or_gravity(joint):
    top = sm.grid((5, 5))
    sim = build(Scene(top, sm.Material(**joint)))
    sim.step(200)  # 2 s
    p = sim.state().node_positions
    assert measure.d_mean(top.positions, p, sim.scene.fixed) == pytest.approx(0, abs=1e-6)
    assert np.abs(p - top.positions).max() < 1e-6
    assert sim.time == pytest.approx(2.0)


# Two combinations are mechanisms and need not come to rest: a 4-connected grid of axial
# springs has no shear stiffness, and Unity's coincident-anchor spring on freely rotating nodes
# lets nodes orbit their anchors, which its axial damper does not damp.
MECHANISMS = {("spring-axial", "grid4"), ("spring-unity", "grid4"), ("spring-unity", "beehive")}


@pytest.mark.parametrize("kind", TOPOLOGIES)
@pytest.mark.parametrize("joint_id", JOINT_OPTIONS)
def test_every_joint_and_topology_builds_and_settles(kind, joint_id):
    top = TOPOLOGIES[kind]()
    mat = sm.Material(node_gravity=True, collider_radius=0.5, **JOINT_OPTIONS[joint_id])
    result, sim = run_scene(Scene(top, mat), criterion=RestCriterion(max_time=30))
    if (joint_id, kind) in MECHANISMS:
        assert result.max_deflection < 3.0  # bounded, whether or not it came to rest
    else:
        assert result.settled, result.reason
    assert result.d_mean > 0  # sagged under its own weight
    fixed = sim.scene.fixed  # kinematic: they stay put (to PhysX's float32 precision)
    p = sim.state().node_positions
    np.testing.assert_allclose(p[fixed], top.positions[fixed], atol=1e-6)


def _cube_d_mean(mass, k=10.0, joint="configurable", **kw):
    top = sm.grid((6, 6))
    mat = sm.Material(joint=joint, k=k, c=k / 10, collider_radius=0.5, **kw)
    result, _ = run_scene(Scene(top, mat, (Box(edge=2, mass=mass),)), criterion=RestCriterion())
    assert result.settled, result.reason
    return result


def test_d_mean_grows_with_mass_and_falls_with_k():
    light, heavy = _cube_d_mean(0.5), _cube_d_mean(2.0)
    assert heavy.d_mean > 1.5 * light.d_mean
    soft, stiff = _cube_d_mean(1.0, k=10.0), _cube_d_mean(1.0, k=40.0)
    assert stiff.d_mean < 0.8 * soft.d_mean
    assert stiff.k_eq > 1.25 * soft.k_eq
    # The load rests on the mesh: the contact force carries its weight.
    assert heavy.contact_force == pytest.approx(2.0 * 9.81, rel=0.05)
    assert heavy.k_eq == pytest.approx(2.0 * 9.81 / heavy.d_mean)


def test_same_scenario_twice_gives_identical_numbers():
    a, b = _cube_d_mean(1.0), _cube_d_mean(1.0)
    assert (a.d_mean, a.load_height, a.steps) == (b.d_mean, b.load_height, b.steps)


def test_configurable_sheet_sags_less_than_spring_sheet():
    """The paper's Fig. 4: a sheet held along one edge, under gravity."""
    top = sm.grid((6, 6), size=(3, 3))
    tip = np.isclose(top.positions[:, 0], top.positions[:, 0].max())
    sag = {}
    for joint in ("spring", "configurable"):
        mat = sm.Material(joint=joint, k=100, c=10, fixed="edge-xmin", node_gravity=True)
        sim = build(Scene(top, mat))
        series = []
        for _ in range(30):
            sim.step(10)
            series.append(-sim.state().node_positions[tip, 2].mean())
        sag[joint] = float(np.mean(series[10:]))
    assert sag["configurable"] < 0.5 * sag["spring"]
    assert sag["spring"] > 0.5  # collapses like wet paper


def test_colliders_on_every_layer_resist_penetration():
    """The paper's section 2.3: colliders on the top layer only let the cube sink through."""
    top = sm.multilayer((8, 8), size=(8, 8), layers=3, separation=0.5)
    heights = {}
    for colliders in ("all", "top"):
        mat = sm.Material(
            joint="configurable", colliders=colliders, collider_radius=0.3, freeze_bottom_layer=True
        )
        result, sim = run_scene(
            Scene(top, mat, (Box(edge=1.0, mass=5.0),)), criterion=RestCriterion(max_time=10)
        )
        heights[colliders] = sim.state().object_poses[0, 2]
    assert heights["all"] > heights["top"] + 1.0


def test_collision_filtering_nodes_ignore_each_other_but_not_objects():
    # Node spheres overlap (radius = spacing) yet the unloaded mesh stays put (test above);
    # a sphere dropped on the mesh stops on it.
    top = sm.grid((4, 4))
    scene = Scene(top, sm.Material(joint="configurable"), (Sphere(radius=0.5, mass=0.2),))
    sim = build(scene)
    sim.step(200)
    assert sim.state().object_poses[0, 2] > -0.5


def test_ground_plane_and_posed_objects():
    top = sm.grid((2, 2), size=(1, 1))
    scene = Scene(
        top,
        sm.Material(),
        (Box(edge=0.2, mass=1.0, position=(5.0, 0.0, 1.0)),),
        ground=Ground(height=0.0),
    )
    sim = build(scene)
    sim.step(200)
    assert sim.state().object_poses[0, 2] == pytest.approx(0.1, abs=0.01)
    assert sim.contact_forces()[0, 2] == pytest.approx(9.81, rel=0.05)


def test_rest_detection_reports_a_run_that_did_not_settle():
    top = sm.grid((6, 6))
    mat = sm.Material(joint="configurable", c=0.0, node_gravity=True)
    sim = build(Scene(top, mat), options={"profile": "accurate"})
    run = run_until_rest(sim, RestCriterion(max_time=0.5))
    assert not run.settled and "not settled" in run.reason
    assert run.sim_time == pytest.approx(0.5)


def test_a_load_that_falls_through_is_not_reported_as_a_measurement():
    top = sm.multilayer((8, 8), size=(8, 8), layers=3, separation=0.5)
    mat = sm.Material(joint="configurable", colliders="top", collider_radius=0.3)
    result, _ = run_scene(
        Scene(top, mat, (Box(edge=1.0, mass=5.0),)), criterion=RestCriterion(max_time=10)
    )
    assert not result.settled and "fell through" in result.reason


def _centre_node_sag(material, profile="unity", spring_joint="distance"):
    """Static sag of the one free node of a 2 x 2-cell grid (8 links to fixed neighbours)."""
    top = sm.grid((2, 2))
    sim = build(Scene(top, material), options={"profile": profile, "spring_joint": spring_joint})
    run = run_until_rest(sim, RestCriterion(max_time=20))
    assert run.settled, run.reason
    return top, -(sim.state().node_positions[4, 2] - top.positions[4, 2])


@pytest.mark.parametrize(
    "profile, rel",
    # Under the unity profile PhysX puts slow bodies to sleep (threshold 0.005 as in the
    # original), which stops a node short of (or past) equilibrium by a few percent.
    [("accurate", 0.01), ("unity", 0.1)],
)
@pytest.mark.parametrize("tolerance", [0.0, 0.025])
def test_unity_spring_is_a_linear_spring_with_tolerance(profile, rel, tolerance):
    # Coincident anchors: every link stretches by the node's displacement z, and PhysX's
    # tolerance lets it act only beyond that: sum(k_i) * (z - tol) = m g.
    mat = sm.Material(
        spring_model="unity", node_gravity=True, node_mass=1.0, freeze_rotation=True,
        tolerance=tolerance, c=2.0,
    )  # fmt: skip
    top, sag = _centre_node_sag(mat, profile)
    k, _ = mat.link_coefficients(top)
    k_sum = k[(top.links == 4).any(axis=1)].sum()
    assert sag == pytest.approx(9.81 / k_sum + tolerance, rel=rel)


def test_axial_spring_has_its_rest_length():
    from scipy.optimize import brentq

    mat = sm.Material(spring_model="axial", node_gravity=True, node_mass=0.2, c=0.5)
    top, sag = _centre_node_sag(mat, "accurate")
    k, _ = mat.link_coefficients(top)
    mine = (top.links == 4).any(axis=1)
    horiz = top.rest_length[mine]  # the links start flat

    def net_up(z):  # vertical spring force at depth z minus weight
        length = np.hypot(horiz, z)
        return float(np.sum(k[mine] * (length - horiz) * z / length)) - 0.2 * 9.81

    assert sag == pytest.approx(brentq(net_up, 1e-6, 10.0), rel=0.01)


def test_a_link_too_stiff_for_physx_says_so_in_the_result():
    top = sm.grid((4, 4))
    stiff = sm.Material(k=1e7, spring_model="axial", freeze_rotation=True)
    result, sim = run_scene(Scene(top, stiff, (Box(edge=1.0, mass=1.0),)), "physx")
    assert "under-delivers" in result.reason and "376" in result.reason
    assert result.diagnostics["stiffness"] == pytest.approx(376, rel=0.01)
    soft = sm.Material(spring_model="axial", freeze_rotation=True)
    result, _ = run_scene(Scene(top, soft, (Box(edge=1.0, mass=1.0),)), "physx", None,
                          RestCriterion(max_time=20))  # fmt: skip
    assert result.diagnostics["warnings"] == [] and "under-delivers" not in result.reason


def test_the_d6_spring_joint_is_the_same_linear_spring_without_the_dead_band():
    """D6 linear drives towards the start offset: k (d - d0), with no tolerance band."""
    mat = sm.Material(spring_model="unity", node_gravity=True, node_mass=1.0,
                      freeze_rotation=True, tolerance=0.0, c=2.0)  # fmt: skip
    top, sag = _centre_node_sag(mat, "accurate", "d6")
    k, _ = mat.link_coefficients(top)
    assert sag == pytest.approx(9.81 / k[(top.links == 4).any(axis=1)].sum(), rel=0.01)


def test_the_d6_spring_joint_holds_the_paper_s_cube_where_the_distance_joint_loses_it():
    from springmesh.reproduce.protocol import Case, run_case

    lost = run_case(Case("sj-unity", 10, 10.0, 4.0, options={"profile": "unity"}))
    held = run_case(Case("sj-unity", 10, 10.0, 4.0,
                         options={"profile": "accurate", "spring_joint": "d6"}))  # fmt: skip
    assert "fell through" in lost["reason"]
    assert held["settled"] and abs(held["oracle_rel_err"]) < 0.02, held["reason"]


def test_a_bad_spring_joint_is_refused_by_name():
    from springmesh.errors import ParameterError

    with pytest.raises(ParameterError, match="spring_joint"):
        build(Scene(sm.grid((2, 2)), sm.Material()), options={"spring_joint": "hinge"})
