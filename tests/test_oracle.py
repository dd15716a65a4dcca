"""The static-equilibrium oracle against closed forms (engines against it: tests/engines/)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import springmesh as sm
from springmesh import oracle
from springmesh.scene import Box, Scene
from tests.helpers import vertical_chain


@pytest.mark.parametrize("model", ["axial", "unity"])
@pytest.mark.parametrize("n", [2, 5])
def test_chain_matches_closed_form(model, n):
    top = vertical_chain(n)
    mat = sm.Material(k=7.0, node_mass=0.3, node_gravity=True, spring_model=model, tolerance=0)
    res = oracle.solve(Scene(top, mat))
    # Link i carries the weight of the n-1-i nodes below it.
    ext = np.cumsum([(n - 1 - i) * 0.3 * 9.81 / 7.0 for i in range(n - 1)])
    np.testing.assert_allclose(res.positions[1:, 2], -np.arange(1, n) - ext, rtol=1e-7)


def test_unity_tolerance_is_a_dead_zone():
    top = vertical_chain(2)
    mat = sm.Material(k=10.0, node_mass=1.0, node_gravity=True, tolerance=0.025)
    res = oracle.solve(Scene(top, mat))
    assert res.positions[1, 2] == pytest.approx(-1 - 0.981 - 0.025, rel=1e-7)


def test_unity_single_node_on_eight_springs():
    top = sm.grid((2, 2))
    mat = sm.Material(node_gravity=True, node_mass=1.0, tolerance=0.0)
    res = oracle.solve(Scene(top, mat))
    assert -res.positions[4, 2] == pytest.approx(9.81 / (40 + 40 * np.sqrt(2)), rel=1e-7)


def _membrane_exponent(model: str) -> float:
    top = sm.grid((10, 10), size=(20, 20))
    mat = sm.Material(spring_model=model, tolerance=0.0)
    forces, d = [], []
    for m in (0.1, 0.3, 1.0):
        res = oracle.solve(Scene(top, mat, (Box(edge=2, mass=m),)))
        assert res.contact_force == pytest.approx(m * 9.81, rel=1e-3)  # the cube is carried
        forces.append(m * 9.81)
        d.append(res.d_mean)
    return float(np.polyfit(np.log(forces), np.log(d), 1)[0])


def test_pretensionless_membrane_follows_the_cube_root_law():
    # A flat network of axial springs without pretension has no linear stiffness:
    # deflection grows like F^(1/3). The coincident-anchor spring is linear: F^1.
    assert _membrane_exponent("axial") == pytest.approx(1 / 3, abs=0.03)
    assert _membrane_exponent("unity") == pytest.approx(1.0, abs=1e-3)


def test_penalty_has_converged():
    top = sm.grid((6, 6))
    scene = Scene(top, sm.Material(spring_model="axial"), (Box(edge=2, mass=1.0),))
    res = oracle.solve(scene)
    stiffer = oracle.solve(scene, penalty=res.penalty * 100)
    assert stiffer.d_mean == pytest.approx(res.d_mean, rel=1e-4)


def test_oracle_rejects_what_it_cannot_model():
    top = sm.grid((2, 2))
    with pytest.raises(sm.ParameterError, match="objects"):
        oracle.solve(Scene(top, sm.Material(), (Box(), Box())))


def _cj_cube_scene(**material) -> Scene:
    # The fresh-machine issue's case (it used to be solved as Spring Joints without a word).
    return Scene(
        sm.grid((6, 6), size=(4, 4)),
        sm.Material(joint="configurable", friction=0, **material),
        (Box(edge=1.5, mass=2, friction=0),),
    )


def test_configurable_joint_rest_balances_every_force_and_torque():
    scene = _cj_cube_scene()
    res = oracle.solve(scene, load="free")
    assert res.model == "configurable" and res.quaternions is not None
    model = sm.links.model(scene.topology, scene.material)
    terms = model.terms(res.positions, res.quaternions, hessian=False)
    n = scene.topology.n_nodes
    on_node = np.zeros((n, 4, 3))
    for end, nodes in enumerate(scene.topology.links.T.tolist() * 2):
        np.add.at(on_node[:, end], nodes, terms.grad[:, end])
    free = ~scene.fixed
    force, torque = on_node[:, 0] + on_node[:, 1], on_node[:, 2] + on_node[:, 3]
    # the nodes turn (a bent sheet), and each one's torques cancel
    assert np.linalg.norm(Rotation.from_quat(res.quaternions, scalar_first=True).as_rotvec(),
                          axis=1).max() > 0.05  # fmt: skip
    assert np.abs(torque[free]).max() < 1e-6
    # the links' forces carry the cube: they sum to its weight, and vanish off the contacts
    assert -force[free, 2].sum() == pytest.approx(2 * 9.81, rel=1e-6)
    assert res.contact_force == pytest.approx(2 * 9.81, rel=1e-6)


def test_a_free_cube_slides_and_tilts_on_a_turning_mesh_and_not_on_a_symmetric_one():
    # Only a joint's parent carries the anchor: the mesh pushes a centred load sideways.
    free, guided = (oracle.solve(_cj_cube_scene(), load=m) for m in ("free", "guided"))
    assert np.linalg.norm(free.load_pose[:2]) > 0.3  # of a 4 m sheet
    assert free.d_mean == pytest.approx(0.0731, abs=2e-4)  # where msd rests (test_msd)
    assert guided.d_mean > free.d_mean * 1.03
    np.testing.assert_array_equal(guided.load_pose[[0, 1, 4, 5, 6]], 0.0)
    # Spring Joints: the centred cube is the free cube's rest too
    scene = Scene(sm.grid((6, 6), size=(4, 4)), sm.Material(spring_model="axial"),
                  (Box(edge=1.5, mass=2),))  # fmt: skip
    a, b = (oracle.solve(scene, load=m) for m in ("free", "guided"))
    assert a.d_mean == pytest.approx(b.d_mean, rel=1e-6)
    np.testing.assert_allclose(a.load_pose[[0, 1, 4, 5, 6]], 0.0, atol=1e-9)


def test_frozen_configurable_joints_are_zero_length_springs():
    # Without rotations the anchor error is the link vector's change: the linear drive is
    # Unity's spring with no range and no tolerance (well inside the soft limit).
    top = sm.grid((6, 6), size=(4, 4))
    cube = (Box(edge=1.5, mass=2),)
    cj = oracle.solve(Scene(top, sm.Material(joint="configurable", freeze_rotation=True), cube))
    sj = oracle.solve(Scene(top, sm.Material(tolerance=0.0), cube))
    assert cj.quaternions is None
    assert cj.d_mean == pytest.approx(sj.d_mean, rel=1e-7)


def test_a_free_cube_without_rest_says_so():
    # a 1 m cube on spheres of 4 m radius, frictionless: it slides off their tops
    scene = Scene(
        sm.grid((5, 5), size=(20, 20)), sm.Material(joint="configurable", k=10.0, c=1.0),
        (Box(edge=1.0, mass=10.0),),
    )  # fmt: skip
    with pytest.raises(sm.SimulationError, match="free load may have no rest.*guided"):
        oracle.solve(scene, load="free", max_iter=40)
    assert oracle.solve(scene).d_mean > 0  # guided, it rests
