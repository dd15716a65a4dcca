"""The msd engine beyond the contract: its energy and Hessian against finite differences,
closed forms (a spring's period, a box on a ramp), energy that never rises, and the
0.5 % agreement with the oracle at rest on small meshes."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import springmesh as sm
from springmesh import engines, links, oracle
from springmesh.engines.msd import PRECISE_OPTIONS
from springmesh.engines.msd import solver as sv
from springmesh.engines.msd import step as kernel
from springmesh.engines.msd.simulation import link_runs
from springmesh.errors import UnsupportedSceneError
from springmesh.experiment import run_scene
from springmesh.rest import RestCriterion, run_until_rest
from springmesh.scene import GRAVITY, Box, Ground, Scene, Sphere
from tests.helpers import vertical_chain


def captured_step(sim):
    """The arguments of the solver's next step (the problem as the kernels see it)."""
    return sim._step_problem()


@pytest.mark.parametrize(
    "material",
    [
        dict(joint="spring", spring_model="axial"),
        dict(joint="spring", spring_model="unity", tolerance=0.0),
        dict(joint="configurable"),  # nodes rotate: 6 unknowns each
        dict(joint="configurable", freeze_rotation=True),
    ],
)
def test_gradient_and_hessian_match_finite_differences(material):
    top = sm.grid((3, 3), size=(3, 3))
    mat = sm.Material(node_gravity=True, fixed="none", **material)
    box = Box(edge=1.0, mass=1.0, position=(0.2, 0.1, 0.9))
    sim = engines.build(Scene(top, mat, (box,), ground=Ground(height=-0.5)), "msd")
    sim.step(30)  # the box and the ground are touching: contacts with friction take part
    check_derivatives(captured_step(sim))


def check_derivatives(args) -> None:
    """Phi's gradient and H p (the blocks made at the first point) against finite
    differences, for the problem the solver was handed (``captured_step``)."""
    u, u0, free, _, nodes, springs, joints, bodies, contacts, work, *_ = args
    assert len(contacts[0]) > 0
    rng = np.random.default_rng(1)
    v = u + rng.normal(0, 0.3, len(u))
    g, tmp = np.zeros(len(u)), np.zeros(len(u))

    def phi(w):
        return sv.evaluate(w, u0, nodes, springs, joints, bodies, contacts, work, tmp, False)

    sv.evaluate(v, u0, nodes, springs, joints, bodies, contacts, work, g, True)
    eps = 1e-6
    num = np.array([(phi(v + eps * e) - phi(v - eps * e)) / (2 * eps) for e in np.eye(len(u))])
    np.testing.assert_allclose(g, num, atol=1e-7 * np.abs(g).max())
    # H p against the gradient's change along p, at the point where the blocks were made.
    p = rng.normal(0, 1, len(u))
    hp = np.zeros(len(u))
    sv.hess_mul(p, hp, nodes, springs, joints, bodies, contacts, work)
    g1, g2 = np.zeros(len(u)), np.zeros(len(u))
    sv.evaluate(v + eps * p, u0, nodes, springs, joints, bodies, contacts, work, g1, False)
    sv.evaluate(v - eps * p, u0, nodes, springs, joints, bodies, contacts, work, g2, False)
    np.testing.assert_allclose(hp, (g1 - g2) / (2 * eps), atol=1e-4 * np.abs(hp).max())
    assert p @ hp > 0


def test_the_gradient_pass_counts_the_springs_whose_law_switched_since_their_blocks():
    """Unity's dead band: a spring resting in it when its block was made and stretched past
    it at the next iterate is counted (the solver then makes Newton's blocks anew there); one
    that stays in the band, or an axial spring's, is not."""
    top = sm.grid((2, 2), size=(2, 2))
    for model, tolerance, want in (("unity", 0.05, 1), ("axial", 0.0, 0)):
        mat = sm.Material(spring_model=model, tolerance=tolerance, fixed="none")
        sim = engines.build(Scene(top, mat, gravity=0.0), "msd")
        u, u0, free, _, nodes, springs, joints, bodies, contacts, work, *_ = captured_step(sim)
        g = np.zeros(len(u))
        rest = np.zeros(len(u))
        sv.evaluate(rest, u0, nodes, springs, joints, bodies, contacts, work, g, True)
        assert work.switched[0] == 0
        sv.evaluate(rest, u0, nodes, springs, joints, bodies, contacts, work, g, False)
        assert work.switched[0] == 0  # nothing moved: nothing switched
        a, b = springs[0], springs[1]
        real = np.flatnonzero(springs[5] > 0)  # a slot that holds a link
        n = top.n_nodes
        pull = rest.copy()  # node b of one spring moved along the spring, 10 cm in a step
        li = real[0]
        axis = sim.state().node_positions[b[li]] - sim.state().node_positions[a[li]]
        axis /= np.linalg.norm(axis)
        h = nodes[0]
        for d in range(3):
            pull[d * n + b[li]] = 0.1 / h * axis[d]
        sv.evaluate(pull, u0, nodes, springs, joints, bodies, contacts, work, g, False)
        assert work.switched[0] >= want
        if want == 0:
            assert work.switched[0] == 0
        inside = rest.copy()  # 1 mm: still in a 5 cm band
        for d in range(3):
            inside[d * n + b[li]] = 0.001 / h * axis[d]
        sv.evaluate(inside, u0, nodes, springs, joints, bodies, contacts, work, g, False)
        assert work.switched[0] == 0


def test_the_gradient_pass_counts_the_joints_whose_soft_limit_switched_since_their_blocks():
    """A Configurable Joint's Hessian changes within a step only where an axis crosses its
    soft limit (the solver then makes its blocks anew, and otherwise never does): a node
    pulled 10 cm past a 5 cm limit is counted, one moved 1 mm is not."""
    top = sm.grid((2, 2), size=(2, 2))
    mat = sm.Material(joint="configurable", linear_limit=0.05, fixed="none")
    sim = engines.build(Scene(top, mat, gravity=0.0), "msd")
    u, u0, free, _, nodes, springs, joints, bodies, contacts, work, *_ = captured_step(sim)
    assert len(springs[0]) == 0 and len(joints[0]) > 0
    g, rest = np.zeros(len(u)), np.zeros(len(u))
    sv.evaluate(rest, u0, nodes, springs, joints, bodies, contacts, work, g, True)
    assert work.switched[0] == 0 and not work.limit_acts.any()  # at rest: none beyond
    h = nodes[0]
    child = joints[0][np.flatnonzero(joints[3] > 0)[0]]  # a slot that holds a joint
    for dx, want in ((0.1, True), (0.001, False)):
        moved = rest.copy()
        moved[child] = dx / h  # x of the joint's child node, dx in one step
        sv.evaluate(moved, u0, nodes, springs, joints, bodies, contacts, work, g, False)
        assert (work.switched[0] > 0) == want, (dx, work.switched[0])


@pytest.mark.parametrize(
    "material",
    [dict(joint="spring", spring_model="unity"), dict(joint="configurable")],
    ids=["spring", "configurable"],
)
def test_preconditioner_blocks_are_the_hessians_diagonal_blocks(material):
    """P^-1 applied to a node's unknowns inverts H's block of that node: 3x3, or 6x6 (its
    translation and rotation together) where nodes rotate, contacts included."""
    top = sm.grid((6, 6), size=(3, 3))
    mat = sm.Material(node_gravity=True, **material)
    sim = engines.build(Scene(top, mat, (Box(edge=1.2, mass=2.0),)), "msd")
    sim.step(60)  # the box lies on the mesh
    u, u0, free, _, nodes, springs, joints, bodies, contacts, work, *_ = captured_step(sim)
    grad = np.zeros(len(u))
    sv.evaluate(u, u0, nodes, springs, joints, bodies, contacts, work, grad, True)
    n, n_rot = top.n_nodes, nodes[1]
    buf = sv.scratch(len(u), n, n_rot, len(bodies[0]), len(contacts[0]))
    sv.preconditioner(nodes[0], n_rot, bodies, contacts, work, free, buf, True)
    node_inv, body_inv, coupled = buf.node_inv, buf.body_inv, buf.coupled_inv
    pressed = np.abs(work.contact_s).sum(axis=1) > 0  # contacts that push (their blocks)
    touching = contacts[0][(contacts[0] >= 0) & pressed]
    assert len(touching) and n_rot == (n if mat.joint == "configurable" else 0)
    loose = np.flatnonzero(~sim.scene.fixed)[0]  # free, and away from the box
    for i in (int(touching[0]), int(touching[-1]), int(loose)):
        dofs = [d * n + i for d in range(6 if n_rot else 3)]
        block, inverse = np.zeros((len(dofs),) * 2), np.zeros((len(dofs),) * 2)
        for c, j in enumerate(dofs):
            e, out, z = np.zeros(len(u)), np.zeros(len(u)), np.zeros(len(u))
            e[j] = 1.0
            sv.hess_mul(e, out, nodes, springs, joints, bodies, contacts, work)
            sv.precondition(e, z, n, n_rot, node_inv, body_inv, coupled)
            block[:, c], inverse[:, c] = out[dofs], z[dofs]
        np.testing.assert_allclose(inverse @ block, np.eye(len(dofs)), atol=1e-9)


@pytest.mark.parametrize("case", ["spring", "configurable", "surface"])
def test_the_preconditioner_at_the_contacts_nodes_alone_is_the_whole_ones(case):
    """Between two block refreshes only the contacts' nodes (and the bodies) change their
    blocks: the set-up of those alone gives the bits of the whole set-up, at an iterate whose
    contacts pushed differently."""
    options = {}
    if case == "surface":
        scene = between_nodes_scene(Box(edge=0.3, mass=1.0, position=(0.5, 0.5, 0.2)))
        options = {"surface_contact": True}
    else:
        mat = sm.Material(node_gravity=True, joint=case, spring_model="unity")
        scene = Scene(sm.grid((6, 6), size=(3, 3)), mat, (Box(edge=1.2, mass=2.0),))
    sim = engines.build(scene, "msd", options)
    sim.step(60)
    u, u0, free, _, nodes, springs, joints, bodies, contacts, work, *_ = captured_step(sim)
    assert len(contacts[0]) > 0
    if case == "surface":
        assert (contacts[0] == sv.TRIANGLE).any()
    grad = np.zeros(len(u))
    sv.evaluate(u, u0, nodes, springs, joints, bodies, contacts, work, grad, True)
    n, n_rot = scene.topology.n_nodes, nodes[1]
    sizes = len(u), n, n_rot, len(bodies[0]), len(contacts[0])
    part, whole = sv.scratch(*sizes), sv.scratch(*sizes)
    sv.preconditioner(nodes[0], n_rot, bodies, contacts, work, free, part, True)
    before = work.contact_s.copy()
    pressed = u.copy()
    pressed[2 * n : 3 * n] -= 0.5  # the nodes 5 mm a step further down: the contacts change
    sv.evaluate(pressed, u0, nodes, springs, joints, bodies, contacts, work, grad, False)
    assert not np.array_equal(before, work.contact_s)
    sv.preconditioner(nodes[0], n_rot, bodies, contacts, work, free, part, False)
    sv.preconditioner(nodes[0], n_rot, bodies, contacts, work, free, whole, True)
    for name in ("node_inv", "coupled_inv", "body_inv"):
        assert np.array_equal(getattr(part, name), getattr(whole, name)), name


def between_nodes_scene(obj, **material) -> Scene:
    """A coarse axial net (1 m spacing) with small node spheres (0.1 m) and ``obj`` dropped
    over the middle of a cell: it fits between the nodes."""
    mat = sm.Material(spring_model="axial", collider_radius=0.1, k=100.0, c=2.0, **material)
    return Scene(sm.grid((4, 4), size=(4, 4)), mat, (obj,))


def test_gradient_and_hessian_with_surface_contacts():
    box = Box(edge=0.3, mass=1.0, position=(0.5, 0.5, 0.2))
    sim = engines.build(between_nodes_scene(box), "msd", {"surface_contact": True})
    sim.step(40)  # the box lies in the net, on its triangles
    args = captured_step(sim)
    assert (args[8][0] == sv.TRIANGLE).sum() >= 4
    check_derivatives(args)


@pytest.mark.parametrize(
    "obj",
    [
        Box(edge=0.3, mass=1.0, position=(0.5, 0.5, 0.3)),
        Sphere(radius=0.15, mass=1.0, position=(0.5, 0.5, 0.3)),
    ],
    ids=["box", "sphere"],
)
def test_surface_contact_holds_a_load_that_fits_between_the_nodes(obj):
    scene = between_nodes_scene(obj)
    through = engines.build(scene, "msd")
    through.step(100)
    assert through.state().object_poses[0, 2] < -2.0  # nodes alone: it falls through
    sim = engines.build(scene, "msd", {"surface_contact": True})
    sim.step(100)
    lowest = sim.state().node_positions[:, 2].min()
    assert sim.state().object_poses[0, 2] > lowest  # held in the net
    if isinstance(obj, Box):  # (the sphere rolls on in the sagging net)
        sim.step(500)
        force = sim.contact_forces()[0]
        assert force[2] == pytest.approx(obj.mass * GRAVITY, rel=0.01)
        assert sim.diagnostics.max_penetration < 0.1 * 0.1


def test_surface_opens_where_the_mesh_tears():
    box = Box(edge=0.3, mass=20.0, position=(0.5, 0.5, 0.3))
    whole = engines.build(between_nodes_scene(box), "msd", {"surface_contact": True})
    whole.step(300)
    assert whole.state().object_poses[0, 2] > -1.5  # the net holds it
    torn = engines.build(
        between_nodes_scene(box, break_force=50.0), "msd", {"surface_contact": True}
    )
    torn.step(300)
    assert torn.broken_links().any()
    assert torn.state().object_poses[0, 2] < -2.0  # through the hole it tore


@pytest.mark.parametrize(
    "top",
    [
        sm.grid((7, 5), size=(3.5, 2.5)),
        sm.beehive((6, 7)),
        sm.multilayer((4, 4), layers=3),
    ],
    ids=["grid", "beehive", "multilayer"],
)
def test_link_runs_cover_every_link_once_with_consecutive_ends(top):
    rng = np.random.default_rng(2)
    built = np.sort(rng.choice(top.n_links, size=top.n_links * 3 // 4, replace=False))
    slots, a, b, runs = link_runs(top.links, built)
    real = slots >= 0
    assert sorted(slots[real].tolist()) == built.tolist()  # a permutation of the links built
    np.testing.assert_array_equal(a[real], top.links[slots[real], 0])
    np.testing.assert_array_equal(b[real], top.links[slots[real], 1])
    assert (a >= 0).all() and (b < top.n_nodes).all()  # empty links stay on the mesh
    assert runs.dtype == np.uint64 and int(runs[:, 1].sum()) == len(slots)
    for l0, count, a0, b0 in runs.astype(np.int64):
        np.testing.assert_array_equal(a[l0 : l0 + count], a0 + np.arange(count))
        np.testing.assert_array_equal(b[l0 : l0 + count], b0 + np.arange(count))
    assert np.array_equal(np.cumsum(runs[:, 1])[:-1].astype(np.int64), runs[1:, 0].astype(np.int64))
    unfilled = link_runs(top.links, built, fill=0)
    assert (unfilled[0] >= 0).all() and len(runs) < len(unfilled[3])  # fewer, longer runs


def test_orientation_kernels_agree_with_scipy():
    rot = Rotation.random(20, random_state=3)
    q = rot.as_quat(scalar_first=True)
    R = np.empty((20, 3, 3))
    sv.quat_matrices(q, R)
    np.testing.assert_allclose(R, rot.as_matrix(), atol=1e-12)
    w = np.random.default_rng(0).normal(0, 2, (20, 3))
    q2 = q.copy()
    sv.integrate_rotations(q2, w, 0.1)
    want = Rotation.from_rotvec(0.1 * w) * rot
    assert np.allclose(np.abs(np.einsum("ij,ij->i", q2, want.as_quat(scalar_first=True))), 1)
    v, turned = np.random.default_rng(1).normal(size=(20, 3)), np.empty((20, 3))
    sv.rotate_vectors(0.1 * w, v, turned)
    np.testing.assert_allclose(turned, Rotation.from_rotvec(0.1 * w).apply(v), atol=1e-12)
    la, lb = np.arange(10, dtype=np.int64), np.arange(10, 20, dtype=np.int64)
    theta = np.empty((3, 10))  # component-major, as the joints' arrays
    sv.relative_rotations(q, la, lb, R, theta)
    rel = (rot[lb].inv() * rot[la]).as_rotvec()  # in the parent's frame
    np.testing.assert_allclose(theta.T, rot[lb].apply(rel), atol=1e-9)


@pytest.mark.parametrize("spread", [0.0, 1e-9, 1e-3, 0.05, 0.3, 2.0])
def test_relative_rotations_of_small_turns_agree_with_scipy(spread):
    """A mesh's neighbours turn little: the series the kernel sums there, up to the angle
    where it hands over to atan2 (spread 0.2: some links beyond it), to round-off."""
    rng = np.random.default_rng(4)
    parent = Rotation.random(50, random_state=5)
    child = Rotation.from_rotvec(rng.normal(0, spread, (50, 3))) * parent
    rot = Rotation.concatenate([child, parent])
    q, R = rot.as_quat(scalar_first=True), np.empty((100, 3, 3))
    sv.quat_matrices(q, R)
    la, lb = np.arange(50, dtype=np.int64), np.arange(50, 100, dtype=np.int64)
    theta = np.empty((3, 50))
    sv.relative_rotations(q, la, lb, R, theta)
    want = parent.apply((parent.inv() * child).as_rotvec())
    np.testing.assert_allclose(theta.T, want, rtol=1e-12, atol=1e-15)  # a quaternion's round-off


def test_spring_period_is_two_pi_root_m_over_k():
    m, k = 1.0, 10.0
    top = vertical_chain(2)
    mat = sm.Material(k=k, c=0.01, node_mass=m, spring_model="axial", collider_radius=0.1)
    sim = engines.build(Scene(top, mat, gravity=0.0), "msd")
    sim.set_node_forces(np.array([[0, 0, 0], [0, 0, -1.0]]))  # pull, then let go
    sim.step(200)
    sim.set_node_forces(None)
    z, t = [], []
    for _ in range(1500):
        sim.step(1)
        z.append(sim.state().node_positions[1, 2])
        t.append(sim.time)
    z = np.array(z) - np.mean(z)
    up = np.flatnonzero((z[:-1] < 0) & (z[1:] >= 0))  # upward zero crossings
    times = np.array(t)[up] - z[up] * 0.01 / (z[up + 1] - z[up])
    period = np.diff(times).mean()
    assert period == pytest.approx(2 * math.pi * math.sqrt(m / k), rel=0.01)


def test_mechanical_energy_never_rises_with_damping():
    top = sm.grid((5, 5), size=(5, 5))
    mat = sm.Material(k=50.0, c=0.5, node_gravity=True, fixed="edge-xmin", spring_model="axial")
    sim = engines.build(Scene(top, mat), "msd")

    def energy():
        s = sim.state()
        spring = links.spring_terms(top, mat, s.node_positions, hessian=False).energy.sum()
        kinetic = 0.5 * mat.node_mass * (s.node_velocities**2).sum()
        return spring + kinetic + mat.node_mass * GRAVITY * s.node_positions[:, 2].sum()

    e = [energy()]
    for _ in range(150):
        sim.step(1)
        e.append(energy())
    assert np.diff(e).max() <= 1e-9 * abs(e[0]) + 1e-9
    assert e[-1] < e[0] - 0.1  # it did fall and lose energy


def ramp_run(angle_deg: float, mu: float) -> tuple[float, float]:
    """A box on a kinematic ramp tilted by ``angle_deg`` (it falls towards +x), from rest:
    (how far it slid down the ramp, its acceleration down the ramp) over 1 s."""
    a = math.radians(angle_deg)
    turn = Rotation.from_euler("y", a)
    q = tuple(turn.as_quat(scalar_first=True))
    down, normal = turn.apply([1.0, 0, 0]), turn.apply([0, 0, 1.0])
    centre = np.array([20.0, 0, 0])  # the ramp, far from the (fixed) mesh at the origin
    box = Box(
        edge=0.5, mass=2.0, friction=mu, position=tuple(centre + 0.351 * normal), quaternion=q
    )
    sim = engines.build(Scene(sm.grid((1, 1)), sm.Material(), (box,)), "msd")
    sim.add_kinematic_box((3.0, 1.0, 0.1), centre, q, friction=mu)
    sim.step(30)  # it lands on the ramp
    p0, v0 = sim.state().object_poses[0, :3].copy(), sim.state().object_velocities[0, :3] @ down
    sim.step(100)
    s = sim.state()
    return float((s.object_poses[0, :3] - p0) @ down), float(s.object_velocities[0, :3] @ down - v0)


def test_box_on_a_ramp_rests_below_atan_mu_and_slides_above():
    mu = 0.5  # atan(0.5) = 26.6 degrees
    slid, accel = ramp_run(20.0, mu)
    assert abs(slid) < 1e-4 and abs(accel) < 1e-3  # it sticks: no creep
    a = math.radians(35.0)
    slid, accel = ramp_run(35.0, mu)
    assert accel == pytest.approx(GRAVITY * (math.sin(a) - mu * math.cos(a)), rel=0.03)
    assert slid > 0.4 * accel


@pytest.mark.parametrize("model", ["axial", "unity"])
def test_sheet_under_gravity_agrees_with_the_oracle(model):
    top = sm.grid((6, 6), size=(6, 6))
    mat = sm.Material(k=20.0, c=1.0, node_gravity=True, spring_model=model, tolerance=0.0)
    scene = Scene(top, mat)
    sim = engines.build(scene, "msd")
    run = run_until_rest(sim, RestCriterion(speed=1e-5, max_time=60))
    assert run.settled, run.reason
    got = sm.measure.d_mean(top.positions, sim.state().node_positions, scene.fixed)
    assert got == pytest.approx(oracle.solve(scene).d_mean, rel=0.005)


def test_configurable_joints_rest_on_the_oracle_without_friction():
    # The nodes turn, and the frictionless cube slides 0.44 m and tilts on the turning mesh:
    # the oracle's free cube finds the same rest (the guided one is 4 % deeper).
    top = sm.grid((6, 6), size=(4, 4))
    scene = Scene(top, sm.Material(joint="configurable", friction=0.0),
                  (Box(edge=1.5, mass=2.0, friction=0.0),))  # fmt: skip
    result, sim = run_scene(scene, "msd", PRECISE_OPTIONS, RestCriterion())
    assert result.settled, result.reason
    want = oracle.solve(scene, load="free")
    assert result.d_mean == pytest.approx(want.d_mean, rel=0.005)
    np.testing.assert_allclose(sim.state().object_poses[0, :3], want.load_pose[:3], atol=2e-3)
    np.testing.assert_allclose(sim.state().node_positions, want.positions, atol=5e-4)


def test_a_configurable_cantilever_agrees_with_the_oracle():
    # One edge held, the sheet hangs by its joints' bending (the angular drives) alone.
    top = sm.grid((6, 6), size=(4, 4))
    mat = sm.Material(joint="configurable", node_gravity=True, node_mass=0.01, fixed="edge-xmin")
    scene = Scene(top, mat)
    sim = engines.build(scene, "msd", PRECISE_OPTIONS)
    run = run_until_rest(sim, RestCriterion(speed=1e-4, max_time=60))
    assert run.settled, run.reason
    want = oracle.solve(scene)
    np.testing.assert_allclose(sim.state().node_positions, want.positions, atol=1e-3)


# The cube's edges lie between node rows: a frictionless cube over a row of node spheres is
# on a ridge and slides off it (the oracle holds it centred). The axial net needs a larger
# cube to be stable without friction (on a 6 x 6 net a 1.5 m cube tips into a corner).
# On the 8 x 8 Unity net a node under the cube drifts at 1.8 mm/s in the dead zone (all its
# links inside the tolerance: neither spring nor damper acts), and the frictionless cube on the
# net's centre is a saddle that it leaves, after about 25 s, wherever round-off sends it: the
# rest there is judged at 2.5 mm/s, reached at about 10 s, still on the centre.
@pytest.mark.parametrize(
    "model, cells, size, edge, mass, speed",
    [
        ("unity", 6, 6, 1.5, 1.0, 1e-4),
        ("unity", 8, 20, 6.0, 10.0, 2.5e-3),
        ("axial", 8, 20, 6.0, 10.0, 1e-4),
    ],
)
def test_d_mean_within_half_a_percent_of_the_oracle_without_friction(
    model, cells, size, edge, mass, speed
):
    top = sm.grid((cells, cells), size=(size, size))
    mat = sm.Material(spring_model=model, freeze_rotation=True, friction=0.0)
    scene = Scene(top, mat, (Box(edge=edge, mass=mass, friction=0.0),))
    result, sim = run_scene(scene, "msd", None, RestCriterion(speed=speed))
    assert result.settled, result.reason
    assert result.d_mean == pytest.approx(oracle.solve(scene).d_mean, rel=0.005)
    assert result.contact_force == pytest.approx(mass * GRAVITY, rel=0.005)
    assert sim.diagnostics.unconverged_steps == 0
    assert sim.diagnostics.max_penetration < 0.05 * mat.radius(top)


def test_relative_tolerance_saves_work_in_motion_and_leaves_the_rest_state_exact():
    # rtol (off by default) loosens the solve to a fraction of the step's velocity change while
    # the mesh moves; as it comes to rest the change vanishes and the absolute tolerance
    # governs, so the rest state is the one a solve to the absolute tolerance alone reaches.
    top = sm.grid((6, 6), size=(6, 6))
    mat = sm.Material(spring_model="unity", freeze_rotation=True, friction=0.0)
    scene = Scene(top, mat, (Box(edge=1.5, mass=1.0, friction=0.0),))
    runs = {}
    for rtol in (0.0, 1e-3):
        result, sim = run_scene(scene, "msd", {"rtol": rtol}, RestCriterion(speed=1e-4))
        assert result.settled, result.reason
        runs[rtol] = result.d_mean, sim.diagnostics.cg_iterations / sim.diagnostics.steps
    assert engines.make_options("msd").rtol == 0.0
    assert runs[1e-3][0] == pytest.approx(runs[0.0][0], rel=1e-4)
    assert runs[1e-3][1] < 0.9 * runs[0.0][1]
    assert engines.precise_options("msd")["rtol"] == 0.0  # static measurements solve to round-off


def test_fig4_cloth_is_stable_at_the_papers_step_and_settles_on_the_oracle():
    # k = 1000, c = 100 on 0.01 kg nodes: dt sqrt(k_node / m) ~ 10 and dt c_node / m ~ 1000,
    # far beyond explicit Euler; PhysX's PGS settles this sheet with 5x the oracle's sag.
    top = sm.grid((10, 10), size=(5, 5))
    mat = sm.Material(k=1000.0, c=100.0, fixed="edge-xmin", node_gravity=True, freeze_rotation=True)
    scene = Scene(top, mat)
    sim = engines.build(scene, "msd")
    run = run_until_rest(sim, RestCriterion(max_time=30))
    assert run.settled, run.reason
    tip = np.isclose(top.positions[:, 0], top.positions[:, 0].max())
    sag = -(sim.state().node_positions[tip, 2] - top.positions[tip, 2]).mean()
    want = -(oracle.solve(scene).positions[tip, 2] - top.positions[tip, 2]).mean()
    assert sag == pytest.approx(want, rel=0.005)
    assert sim.diagnostics.unconverged_steps == 0


def test_strain_stiffening_spring_rests_where_the_stiffened_law_balances_the_pull():
    # k = k0 + (strain alpha)^2 with strain = stretch / r: at rest F = k(strain) * stretch.
    k0, alpha, pull = 20.0, 30.0, 6.0
    mat = sm.Material(
        k=k0, c=2.0, node_mass=0.1, spring_model="axial", collider_radius=0.2,
        strain_stiffening=alpha,
    )  # fmt: skip
    sim = engines.build(Scene(vertical_chain(2), mat, gravity=0.0), "msd")
    sim.set_node_forces(np.array([[0, 0, 0], [0, 0, -pull]]))
    run = run_until_rest(sim, RestCriterion(speed=1e-5, max_time=30))
    assert run.settled, run.reason
    stretch = -1.0 - sim.state().node_positions[1, 2]
    roots = np.roots([alpha**2, 0.0, k0, -pull])  # (alpha^2 s^2 + k0) s = F, r = 1
    want = float(roots[np.isclose(roots.imag, 0) & (roots.real > 0)].real[0])
    assert stretch == pytest.approx(want, rel=1e-3)
    assert stretch < pull / k0  # stiffer than the linear spring


def test_physx_refuses_strain_dependent_links_by_name():
    mat = sm.Material(strain_stiffening=1.0)
    with pytest.raises(UnsupportedSceneError, match="strain_stiffening"):
        engines.build(Scene(sm.grid((2, 2)), mat), "physx")


def test_a_contact_too_soft_for_its_load_is_said_in_the_result():
    import springmesh as sm
    from springmesh.experiment import run_scene
    from springmesh.rest import RestCriterion
    from springmesh.scene import Box, Scene

    scene = Scene(sm.grid((6, 6), size=(6, 6)), sm.Material(spring_model="axial",
                  freeze_rotation=True), (Box(edge=2, mass=5),))  # fmt: skip
    crit = RestCriterion(max_time=3)
    stiff, _ = run_scene(scene, "msd", {"contact_stiffness": 100.0}, crit)
    soft, _ = run_scene(scene, "msd", {"contact_stiffness": 0.5}, crit)
    assert stiff.diagnostics["warnings"] == [] and "penetrated" not in stiff.reason
    assert soft.diagnostics["max_penetration"] > 0.1 * 1.0  # the node radius is 1 m
    assert "contact_stiffness" in soft.reason and soft.diagnostics["warnings"]
    # With contact_penetration the load raises a node contact's stiffness (up to 10x): the
    # contact soft for its inertia sinks less than half as deep under the 5 kg cube.
    loaded, _ = run_scene(
        scene, "msd", {"contact_stiffness": 0.5, "contact_penetration": 0.01}, crit
    )
    assert loaded.diagnostics["warnings"] == [] and "penetrated" not in loaded.reason
    assert loaded.diagnostics["max_penetration"] < 0.5 * soft.diagnostics["max_penetration"]


def test_contact_penetration_is_off_by_default_and_checked_by_name():
    from springmesh.engines.msd import Options
    from springmesh.errors import ParameterError

    assert Options().contact_penetration is None
    with pytest.raises(ParameterError, match="contact_penetration"):
        Options(contact_penetration=0.0)


def test_the_first_compilation_is_said_in_one_line(monkeypatch, capsys):
    import json

    import springmesh.engines.msd as msd
    from springmesh.cli import main

    monkeypatch.setattr(msd, "kernels_ready", lambda: False)
    monkeypatch.setattr(msd, "_asked", False)
    args = ["simulate", "grid", "--cells", "2", "2", "--engine", "msd", "--max-time", "0.05"]
    assert main([*args, "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["engine"] == "msd"
    assert err.strip().splitlines() == [
        "springmesh: note: msd: compiling its kernels for the first time (about a minute; "
        "cached afterwards)"
    ]
    engines.build(Scene(sm.grid((2, 2)), sm.Material()), "msd")
    assert main([*args, "--json"]) == 0
    assert capsys.readouterr().err == ""  # said once a process
    monkeypatch.undo()
    assert msd.kernels_ready() is True  # compiled in this process by now


def test_steps_one_call_at_a_time_equal_one_call_of_many_and_survive_a_regrown_memory():
    """step(1) goes through advance's compiled entry point after its first call (step.entry),
    step(n) makes the n steps in one call: the same bytes. A body dropped in and the contacts'
    memory growing replace the kernel's arguments: the entry is looked up again."""
    top = sm.grid((6, 6), size=(3, 3))
    mat = sm.Material(node_gravity=True, joint="configurable")
    scene = Scene(top, mat, (Box(edge=1.2, mass=2.0),))
    a, b = engines.build(scene, "msd"), engines.build(scene, "msd")
    a.step(40)
    for _ in range(40):
        b.step(1)
    for sim in (a, b):
        sim.add_object(Box(edge=0.6, mass=1.0))  # new arrays: a new entry
        sim._grow_memory(4 * len(sim._memory.keys))  # new memory: a new entry
    a.step(30)
    for _ in range(30):
        b.step(1)
    sa, sb = a.state(), b.state()
    assert sa.node_positions.tobytes() == sb.node_positions.tobytes()
    assert sa.object_poses.tobytes() == sb.object_poses.tobytes()
    assert b._entry is not None and b._entry is not kernel.advance  # the compiled entry ran


@settings(max_examples=60, deadline=None)
@given(
    values=st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=0, max_size=40),
    cut=st.integers(0, 40),
)
def test_the_kernels_reductions_are_numpys(values, cut):
    """max_abs (eight lanes, any order: the same bits), dot and lane_sum against numpy, over
    the first n entries (n not a multiple of eight included)."""
    a = np.array(values, dtype=float)
    n = min(cut, len(a))
    assert sv.max_abs(a, n) == (np.abs(a[:n]).max() if n else 0.0)
    np.testing.assert_allclose(sv.lane_sum(a, n), a[:n].sum(), atol=1e-9 * (1 + np.abs(a).sum()))
    np.testing.assert_allclose(sv.dot(a, a), a @ a, rtol=1e-12)
