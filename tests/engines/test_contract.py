"""The contract every registered engine passes, unchanged: physics against closed forms and
the oracle, the protocol's guarantees, and the capabilities an engine claims.

Parametrised over ``springmesh.engines.ENGINES``; an engine whose package is missing skips.
Tolerances are the contract's, not an engine's: an engine that needs other options to meet
them names them in ``EXACT_OPTIONS``.
"""

import math

import numpy as np
import pytest

import springmesh as sm
from springmesh import engines, oracle, rotations
from springmesh.engines import KinematicBodies, KinematicPaths, RuntimeEdits, State
from springmesh.engines.protocol import diagnostics_of
from springmesh.errors import (
    EngineUnavailableError,
    ParameterError,
    SimulationError,
    UnsupportedSceneError,
)
from springmesh.experiment import run_scene
from springmesh.rest import RestCriterion, check_state, run_until_rest
from springmesh.scene import GRAVITY, Box, Ground, Scene, Sphere
from tests.helpers import vertical_chain

# Options under which an engine is at its most exact without contact (PhysX: TGS, no
# sleeping; its default PGS profile sleeps a few percent short of equilibrium). Scenes with a
# load use the engine's defaults: under a cube PhysX's TGS never comes to rest (measured).
EXACT_OPTIONS = {"physx": {"profile": "accurate"}}


@pytest.fixture(params=engines.ENGINES)
def engine(request):
    name = request.param
    if not engines.available(name):
        pytest.skip(f"engine {name!r}: package {engines.engine_module(name).PACKAGE} missing")
    return name


def build(scene, engine, exact=True):
    return engines.build(scene, engine, EXACT_OPTIONS.get(engine) if exact else None)


def far_mesh():
    """A 1-cell mesh whose four nodes are all fixed (perimeter): it only gives a scene."""
    return sm.grid((1, 1), size=(1, 1))


# -- physics ---------------------------------------------------------------------------------
def test_free_fall(engine):
    scene = Scene(far_mesh(), sm.Material(), (Box(edge=1, mass=2, position=(50, 0, 0)),))
    sim = build(scene, engine)
    n = 2000  # 20 s: a fixed-step integrator's O(dt/t) offset is 5e-4 here
    sim.step(n)
    s = sim.state()
    t = n * scene.dt
    assert s.time == pytest.approx(t)
    assert -s.object_poses[0, 2] == pytest.approx(0.5 * GRAVITY * t * t, rel=1e-3)
    assert -s.object_velocities[0, 2] == pytest.approx(GRAVITY * t, rel=1e-3)
    np.testing.assert_allclose(s.object_poses[0, :2], [50, 0], atol=1e-6)


@pytest.mark.parametrize("model", ["axial", "unity"])
@pytest.mark.parametrize("n", [2, 5])
def test_hanging_chain_against_oracle(engine, model, n):
    top = vertical_chain(n)
    mat = sm.Material(
        k=50.0, c=2.0, node_mass=0.1, node_gravity=True, spring_model=model, tolerance=0.0,
        freeze_rotation=True, collider_radius=0.2,
    )  # fmt: skip
    scene = Scene(top, mat)
    sim = build(scene, engine)
    run = run_until_rest(sim, RestCriterion(max_time=30))
    assert run.settled, run.reason
    want = oracle.solve(scene).positions
    got = sim.state().node_positions
    sag_want = top.positions[1:, 2] - want[1:, 2]
    sag_got = top.positions[1:, 2] - got[1:, 2]
    np.testing.assert_allclose(sag_got, sag_want, rtol=0.02)


@pytest.mark.parametrize("model", ["axial", "unity"])
@pytest.mark.parametrize("cells, size, edge, mass", [(6, 6, 2.0, 1.0), (5, 20, 4.0, 10.0)])
def test_mesh_under_cube_against_oracle(engine, cells, size, edge, mass, model, request):
    # Spring Joints under a load. PhysX's PGS does not solve Unity's off-centre anchors under
    # a cube (measured: not settled in 60 s on 6x6, the load lost on 5x5; docs/engine.md).
    # msd and MuJoCo: within 0.02 % of the oracle on 5x5, and both +1.72 % on 6x6, with or
    # without friction, settled to 1e-5 m/s: Unity's tolerance is a 25 mm dead band in which
    # a link pulls on nothing, so the rest there is not unique (1 mm of D_mean here).
    if engine == "physx" and model == "unity":
        request.applymarker(pytest.mark.xfail(
            strict=True, reason="PhysX's distance joints lose or never rest under the cube"
        ))  # fmt: skip
    top = sm.grid((cells, cells), size=(size, size))
    mat = sm.Material(spring_model=model, freeze_rotation=True)
    scene = Scene(top, mat, (Box(edge=edge, mass=mass),))
    result, sim = run_scene(scene, engine, None, RestCriterion())
    assert result.settled, result.reason
    o = oracle.solve(scene)
    assert result.d_mean == pytest.approx(o.d_mean, rel=0.02)
    # At rest the mesh carries the load: the contact force is its weight.
    assert result.contact_force == pytest.approx(mass * GRAVITY, rel=0.02)


# PhysX's D6 joint misses the cantilever: measured D_mean +9.9 % (PGS) and +6.6 % (TGS) with
# 10 g nodes, +119 % and +25 % with 3 g nodes, settled (msd and MuJoCo: within 1e-4 of
# both). Its swing and twist drives are solved iteratively against light bodies.
CJ_KNOWN_MISSES = {
    ("physx", "edge-xmin"): "PhysX's D6 cantilever sags 7-10 % more (docs/oracle.md)"
}


@pytest.mark.parametrize("fixed, node_mass", [("perimeter", 0.1), ("edge-xmin", 0.01)])
def test_configurable_sheet_against_oracle(engine, fixed, node_mass, request):
    # The Configurable Joint's law, nodes turning: a sheet under its own weight, held at its
    # perimeter or as a cantilever, which hangs by its angular drives (its tip sags 0.79 m,
    # 18x the sag with the rotations frozen). Measured on the perimeter sheet: msd, PhysX
    # PGS and MuJoCo within 1e-5 of the oracle's D_mean, PhysX TGS +1.1 % (with 10 g nodes,
    # PGS sleeps 2.6 % short).
    if (engine, fixed) in CJ_KNOWN_MISSES:
        request.applymarker(pytest.mark.xfail(strict=True, reason=CJ_KNOWN_MISSES[engine, fixed]))
    top = sm.grid((6, 6), size=(4, 4))
    mat = sm.Material(joint="configurable", node_gravity=True, node_mass=node_mass, fixed=fixed)
    scene = Scene(top, mat)
    sim = build(scene, engine, exact=False)
    run = run_until_rest(sim, RestCriterion(speed=1e-4, max_time=60))
    assert run.settled, run.reason
    want = oracle.solve(scene)
    got = sim.state().node_positions
    assert sm.measure.d_mean(top.positions, got, scene.fixed) == pytest.approx(
        want.d_mean, rel=0.005
    )
    np.testing.assert_allclose(got, want.positions, atol=2e-3)


# Deformed and moving: a 4x4 sheet 15 steps into its fall under its own weight. Unity's
# range is narrow so that some springs act and some do not; the CJ's soft limit (1.5 mm)
# acts on 19 of the anchor errors' 216 components.
LINK_FORCE_MATERIALS = {
    "unity": dict(spring_model="unity", tolerance=0.002, freeze_rotation=True),
    "axial": dict(spring_model="axial", freeze_rotation=True),
    "configurable": dict(joint="configurable", linear_limit=0.0015),
}


# Where an engine's link is not the law, measured, and why.
LINK_FORCE_MISSES = {
    ("mujoco", "configurable", "damper"): (
        "MuJoCo's zero-length tendon damps the anchor error's length only (its rate along e), "
        "and its soft limit has no damper; the law damps every axis of e's rate, and c_l "
        "beyond the limit (2.9 mN of 3.2 mN off here)"
    ),
}


@pytest.mark.parametrize("name", sorted(LINK_FORCE_MATERIALS))
def test_link_forces_are_the_link_models(engine, name):
    """Link by link, springs and dampers apart: the forces the engine applies (read back
    from its joints, tendons or arrays) are the link model's at the engine's own state,
    within 0.1 % of the largest."""
    top = sm.grid((4, 4), size=(2, 2))
    mat = sm.Material(k=50.0, c=2.0, node_gravity=True, node_mass=0.05,
                      **LINK_FORCE_MATERIALS[name])  # fmt: skip
    scene = Scene(top, mat)
    sim = build(scene, engine, exact=False)
    assert isinstance(sim, engines.LinkForces)
    sim.step(15)
    s = sim.state()
    q, w = sim.node_rotations()
    model = sm.links.model(top, mat)
    want = {
        "spring": -model.terms(s.node_positions, q, hessian=False).grad[:, 0],
        "damper": -model.dampers(s.node_positions, q, s.node_velocities, w).grad[:, 0],
    }
    got = dict(zip(("spring", "damper"), sim.link_forces(), strict=True))
    built = np.zeros(top.n_links, bool)
    built[scene.acting_links()] = True
    missed = []
    for part in ("spring", "damper"):
        assert np.isnan(got[part][~built]).all() and np.isfinite(got[part][built]).all()
        scale = np.abs(want[part][built]).max()
        assert scale > 1e-3, part  # the state is deformed and moving
        tol = 1e-3
        off = np.abs(got[part][built] - want[part][built]).max()
        if (engine, name, part) in LINK_FORCE_MISSES:
            missed.append(part)
            assert off > tol * scale, f"{engine} {name} {part} is the law now: drop the miss"
        else:
            assert off <= tol * scale, f"{engine} {name} {part}: {off:.3g} N of {scale:.3g} off"
    if missed:
        pytest.xfail("; ".join(LINK_FORCE_MISSES[engine, name, m] for m in missed))


def test_box_on_ground_feels_its_weight(engine):
    scene = Scene(
        far_mesh(), sm.Material(), (Box(edge=0.4, mass=3.0, position=(5, 0, 0.25)),),
        ground=Ground(height=0.0),
    )  # fmt: skip
    sim = build(scene, engine)
    sim.step(200)
    s = sim.state()
    assert s.object_poses[0, 2] == pytest.approx(0.2, abs=0.01)
    assert sim.contact_forces()[0] == pytest.approx([0, 0, 3.0 * GRAVITY], abs=0.05 * 3 * GRAVITY)


def test_coulomb_friction_holds_below_its_limit_and_slides_above(engine):
    """A four-node mesh resting on the ground, pushed sideways by node forces: half the
    friction limit (mu m g per node) holds it, twice the limit slides it at (F/m - mu g).
    Measured over 1 s: msd on both to round-off; PhysX creeps 19 mm held and slides 1 %
    fast, MuJoCo (soft contacts) creeps 3 mm and slides 3.5 % fast."""
    mu, m, r = 0.5, 0.1, 0.1
    top = sm.grid((1, 1), size=(1, 1))
    mat = sm.Material(fixed="none", node_gravity=True, node_mass=m, collider_radius=r,
                      friction=mu, k=100.0, c=5.0)  # fmt: skip
    moved = {}
    for ratio in (0.5, 2.0):
        sim = build(Scene(top, mat, ground=Ground(height=-r, friction=mu)), engine, exact=False)
        sim.step(50)  # resting on the ground
        start = sim.state().node_positions[:, 0].mean()
        push = np.zeros((top.n_nodes, 3))
        push[:, 0] = ratio * mu * m * GRAVITY
        sim.set_node_forces(push)
        sim.step(100)
        s = sim.state()
        moved[ratio] = s.node_positions[:, 0].mean() - start
        if ratio > 1:
            want = (ratio - 1.0) * mu * GRAVITY * 1.0  # the speed after 1 s of sliding
            assert s.node_velocities[:, 0].mean() == pytest.approx(want, rel=0.05)
    assert abs(moved[0.5]) < 0.02 * moved[2.0]


def test_pinned_nodes_stay_put(engine):
    top = sm.grid((4, 4), size=(4, 4))
    pins = np.zeros(top.n_nodes, bool)
    pins[[0, 4, 12]] = True  # two corners and one interior node
    mat = sm.Material(node_gravity=True, fixed="none", joint="configurable", k=50, c=5)
    sim = build(Scene(top, mat, pins=pins), engine)
    sim.step(100)
    s = sim.state()
    np.testing.assert_array_equal(s.node_pinned, pins)
    np.testing.assert_allclose(s.node_positions[pins], top.positions[pins], atol=1e-6)
    assert (top.positions[~pins, 2] - s.node_positions[~pins, 2]).max() > 0.01  # the rest sags


def test_a_force_on_a_held_node_does_nothing_and_says_nothing(engine, capfd):
    """Forces on every node, the fixed perimeter included (a uniform load, as calibration's
    membranes apply): the held nodes stay put, the others move, no engine complains."""
    top = sm.grid((4, 4))
    sim = build(Scene(top, sm.Material(joint="configurable", k=50, c=5)), engine)
    f = np.zeros((top.n_nodes, 3))
    f[:, 2] = -0.05
    sim.set_node_forces(f)
    sim.step(50)
    s = sim.state()
    held = top.perimeter
    np.testing.assert_allclose(s.node_positions[held], top.positions[held], atol=1e-6)
    assert (top.positions[~held, 2] - s.node_positions[~held, 2]).min() > 1e-4
    assert "critical" not in capfd.readouterr().err.lower()


def test_two_identical_runs_are_identical(engine):
    def once():
        scene = Scene(sm.grid((5, 5)), sm.Material(joint="configurable"), (Box(edge=2, mass=1),))
        sim = build(scene, engine)
        sim.step(150)
        return sim.state()

    a, b = once(), once()
    np.testing.assert_array_equal(a.node_positions, b.node_positions)
    np.testing.assert_array_equal(a.object_poses, b.object_poses)


def test_guard_raises_on_explosion_and_names_the_step(engine):
    top = sm.grid((4, 4))
    sim = build(Scene(top, sm.Material(joint="configurable")), engine)
    f = np.zeros((top.n_nodes, 3))
    f[6] = [0, 0, 1e7]  # 1e9 m/s^2 on a 0.01 kg node
    sim.set_node_forces(f)
    np.testing.assert_array_equal(sim.node_forces(), f)
    with pytest.raises(SimulationError, match=r"blew up.*dt\*sqrt"):
        run_until_rest(sim, RestCriterion(max_time=1))


def test_bad_node_forces_are_refused(engine):
    top = sm.grid((2, 2))
    sim = build(Scene(top, sm.Material()), engine)
    bad = np.zeros((top.n_nodes, 3))
    bad[4, 2] = np.nan
    with pytest.raises(ParameterError, match="forces"):
        sim.set_node_forces(bad)
    with pytest.raises(ParameterError, match="forces"):
        sim.set_node_forces(np.zeros((3, 3)))
    check_state(sim)  # nothing was applied


# -- the protocol ------------------------------------------------------------------------
def test_state_is_a_frozen_snapshot_in_topology_order(engine):
    top = sm.grid((3, 3))
    scene = Scene(top, sm.Material(), (Box(edge=1, mass=1), Sphere(radius=0.3, mass=1)))
    sim = build(scene, engine, exact=False)
    s = sim.state()
    assert isinstance(sim, engines.Simulation) and isinstance(s, State)
    assert sim.engine == engine and sim.scene is scene
    assert s.node_positions.shape == (top.n_nodes, 3) and s.object_poses.shape == (2, 7)
    assert s.object_velocities.shape == (2, 6)
    np.testing.assert_allclose(s.node_positions, top.positions, atol=1e-6)
    np.testing.assert_allclose(s.object_poses[:, :3], [scene.object_position(i) for i in (0, 1)])
    with pytest.raises(ValueError):
        s.node_positions[0, 0] = 1.0
    sim.step(10)
    assert sim.state().time == pytest.approx(0.1) and s.time == 0.0  # the old one is unchanged


def test_options_are_typed_and_checked(engine):
    mod = engines.engine_module(engine)
    opts = engines.make_options(engine, None)
    assert isinstance(opts, mod.Options) and opts.to_dict() == mod.Options().to_dict()
    with pytest.raises(ParameterError, match="no_such_option"):
        engines.make_options(engine, {"no_such_option": 1})
    sim = build(Scene(sm.grid((2, 2))), engine, exact=False)
    assert sim.options == opts
    d = engines.describe(engine)
    assert d["engine"] == engine and d["available"] and d["version"]
    assert set(d["capabilities"]) <= set(engines.CAPABILITIES)


def test_unsupported_scene_is_refused_before_building(engine, monkeypatch):
    mod = engines.engine_module(engine)

    def refuse(scene, options):
        raise UnsupportedSceneError(f"widgets are not supported by {engine}")

    def never(scene, options):
        raise AssertionError("built a scene it had refused")

    monkeypatch.setattr(mod, "check_scene", refuse)
    monkeypatch.setattr(mod, "create", never)
    with pytest.raises(UnsupportedSceneError, match="widgets"):
        engines.build(Scene(sm.grid((2, 2))), engine)


# What each engine really refuses, and the words it names it with (a new engine adds its own).
REFUSALS = {
    "physx": (dict(strain_stiffening=1.0), "strain-dependent"),
    "msd": (dict(bounciness=0.5), "bounciness"),
    "mujoco": (dict(bounciness=0.5), "bounciness"),
}


def test_an_engines_own_refusal_names_what_and_comes_before_building(engine, monkeypatch):
    material, words = REFUSALS[engine]
    scene = Scene(sm.grid((2, 2)), sm.Material(**material))
    mod = engines.engine_module(engine)
    monkeypatch.setattr(mod, "create", lambda *a: pytest.fail("built a scene it refuses"))
    with pytest.raises(UnsupportedSceneError, match=words):
        engines.check_scene(scene, engine)
    with pytest.raises(UnsupportedSceneError, match=words):
        engines.build(scene, engine)


def test_missing_package_is_one_clear_error(engine, monkeypatch):
    monkeypatch.setattr(engines, "available", lambda name: False)
    with pytest.raises(EngineUnavailableError, match=engines.engine_module(engine).PACKAGE):
        engines.build(Scene(sm.grid((2, 2))), engine)


def test_the_engine_module_provides_what_the_protocol_declares(engine):
    mod = engines.engine_module(engine)
    for name in engines.EngineModule.__annotations__:
        assert hasattr(mod, name), name
    for name in ("version", "check_scene", "create"):
        assert callable(getattr(mod, name)), name
    assert issubclass(mod.Options, engines.EngineOptions)
    for name in vars(mod):  # an optional attribute the registry does not know is a typo
        if name.isupper() and name not in ("SUMMARY", "PACKAGE", "CAPABILITIES"):
            assert name in engines.OPTIONAL or not name.endswith("OPTIONS"), name
    for v in engines.variants(engine):
        engines.make_options(engine, v)  # each variant is a valid option set
    engines.make_options(engine, engines.grasp_options(engine))
    engines.make_options(engine, engines.precise_options(engine))
    sim = build(Scene(sm.grid((2, 2))), engine, exact=False)
    sim.step(1)
    d = diagnostics_of(sim)
    assert d is None or (isinstance(d.warnings, tuple) and isinstance(d.to_dict(), dict))


def test_unknown_engine_is_refused():
    with pytest.raises(ParameterError, match="engine"):
        engines.build(Scene(sm.grid((2, 2))), "no-such-engine")


# -- capabilities, where claimed ---------------------------------------------------------------
def claims(engine, capability):
    if capability not in engines.engine_module(engine).CAPABILITIES:
        pytest.skip(f"{engine} does not claim {capability}")


def test_claimed_capabilities_are_implemented(engine):
    sim = build(Scene(sm.grid((2, 2))), engine, exact=False)
    assert set(engines.capabilities_of(sim)) == set(engines.engine_module(engine).CAPABILITIES)


def test_runtime_edits(engine):
    claims(engine, "runtime-edits")
    top = sm.grid((6, 6), size=(6, 6))
    scene = Scene(top, sm.Material(joint="configurable"))
    sim = build(scene, engine, exact=False)
    assert isinstance(sim, RuntimeEdits)
    i = sim.add_object(Box(edge=1.0, mass=1.0))
    assert i == 0 and len(sim.objects) == 1 and scene.objects == () and sim.scene is scene
    s = sim.state()
    assert s.object_poses.shape == (1, 7)
    r = scene.material.radius(top)
    assert s.object_poses[0, 2] == pytest.approx(top.positions[:, 2].max() + r + 0.5 + 0.01)
    centre = int(np.argmin(np.linalg.norm(top.positions[:, :2], axis=1)))
    sim.set_node_pinned(centre, True)
    sim.step(100)  # the box lands on a pinned centre node: it does not move
    s = sim.state()
    assert s.node_pinned[centre]
    np.testing.assert_allclose(s.node_positions[centre], top.positions[centre], atol=1e-6)
    target = top.positions[centre] + [0, 0, 0.3]
    for _ in range(5):
        sim.move_pinned_node(centre, target)
        sim.step(1)
    np.testing.assert_allclose(sim.state().node_positions[centre], target, atol=1e-4)
    sim.set_node_pinned(centre, False)
    assert not sim.state().node_pinned[centre]
    with pytest.raises(ParameterError, match="node"):
        sim.set_node_pinned(0, False)  # fixed by the material
    with pytest.raises(ParameterError, match="node"):
        sim.move_pinned_node(centre, target)  # no longer pinned
    with pytest.raises(ParameterError, match="node"):
        sim.set_node_pinned(top.n_nodes, True)


def test_kinematic_bodies_push_and_feel(engine):
    claims(engine, "kinematic-bodies")
    scene = Scene(
        far_mesh(), sm.Material(), (Sphere(radius=0.2, mass=1.0, position=(5, 0, 0.2)),),
        ground=Ground(height=0.0),
    )  # fmt: skip
    sim = build(scene, engine, exact=False)
    assert isinstance(sim, KinematicBodies)
    pad = sim.add_kinematic_box((0.1, 0.5, 0.5), (4.0, 0, 0.5))
    sim.step(20)
    for k in range(100):  # the pad sweeps +x at 1 m/s through the ball's place
        sim.set_kinematic_target(pad, (4.0 + 0.01 * (k + 1), 0, 0.5))
        sim.step(1)
        forces, _ = sim.kinematic_contact_forces()
        if np.abs(forces[pad]).max() > 0:
            break
    assert sim.kinematic_poses()[pad, 0] == pytest.approx(4.0 + 0.01 * (k + 1), abs=1e-5)
    assert np.abs(forces[pad]).max() > 0, "the pad never touched the ball"
    sim.step(30)
    for k in range(30):
        sim.set_kinematic_target(pad, (4.0 + 0.01 * (k + 1) + 0.01 * k, 0, 0.5))
        sim.step(1)
    assert sim.state().object_poses[0, 0] > 5.05  # the ball was pushed along
    assert math.isfinite(sim.state().object_poses[0, 0])


def _first_touch(sim, pad: int) -> int:
    """Steps until kinematic body ``pad`` (at x = 4) sweeping +x at 1 m/s feels the ball."""
    for k in range(100):
        sim.set_kinematic_target(pad, (4.0 + 0.01 * (k + 1), 0, 0.5))
        sim.step(1)
        if np.abs(sim.kinematic_contact_forces()[0][pad]).max() > 0:
            return k
    raise AssertionError("the pad never touched the ball")


def test_a_kinematic_mesh_is_its_convex_hull(engine):
    """A mesh pad from a box's corners and points inside it meets the ball when the box pad
    does, shares the boxes' indices, and pushes the ball along; a flat one is refused."""
    claims(engine, "kinematic-meshes")
    from springmesh.engines import KinematicMeshes

    ball = (Sphere(radius=0.2, mass=1.0, position=(5, 0, 0.2)),)
    touch = []
    for mesh in (False, True):
        scene = Scene(far_mesh(), sm.Material(), ball, ground=Ground(height=0.0))
        sim = build(scene, engine, exact=False)
        assert isinstance(sim, KinematicMeshes)
        sim.add_kinematic_box((0.1, 0.1, 0.1), (0.0, 3.0, 2.0))  # out of the way: index 0
        half = np.array([0.1, 0.5, 0.5])
        corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * 3)).reshape(3, -1).T * half
        inside = np.random.default_rng(0).uniform(-0.9, 0.9, (20, 3)) * half
        pad = (
            sim.add_kinematic_mesh(np.vstack([corners, inside]), (4.0, 0, 0.5))
            if mesh
            else sim.add_kinematic_box(half, (4.0, 0, 0.5))
        )
        assert pad == 1 and len(sim.kinematic_poses()) == 2
        sim.step(20)
        touch.append(_first_touch(sim, pad))
        for k in range(30):
            sim.set_kinematic_target(pad, (4.0 + 0.01 * (touch[-1] + 2 + 2 * k), 0, 0.5))
            sim.step(1)
        assert sim.state().object_poses[0, 0] > 5.05  # the ball was pushed along
    assert abs(touch[1] - touch[0]) <= 1, touch
    with pytest.raises(ParameterError, match="vertices"):
        sim.add_kinematic_mesh(corners * [1.0, 1.0, 0.0], (0.0, 0.0, 3.0))


def _pad_sweep(engine):
    """A pad sweeping +x through a ball on the ground, and the path it takes: 40 steps."""
    scene = Scene(
        far_mesh(), sm.Material(), (Sphere(radius=0.2, mass=1.0, position=(4.5, 0, 0.2)),),
        ground=Ground(height=0.0),
    )  # fmt: skip
    sim = build(scene, engine, exact=False)
    sim.add_kinematic_box((0.1, 0.5, 0.5), (4.0, 0, 0.5))
    s = np.arange(1, 41)[:, None, None]
    path = np.array([4.0, 0.0, 0.5]) + s * [0.01, 0.0, 0.0]
    turn = np.broadcast_to(rotations.quat_about((0, 0, 1), 0.2), (40, 1, 4)).copy()
    return sim, path, turn


def test_a_kinematic_path_moves_the_boxes_as_step_by_step_targets_do(engine):
    claims(engine, "kinematic-bodies")
    a, path, turn = _pad_sweep(engine)
    b, _, _ = _pad_sweep(engine)
    engines.step_along(a, path, turn)  # one call where the engine has KinematicPaths
    for p, q in zip(path, turn, strict=True):
        b.set_kinematic_target(0, p[0], q[0])
        b.step(1)
    np.testing.assert_allclose(a.kinematic_poses()[0, :3], path[-1, 0], atol=1e-9)
    assert a.state().object_poses[0, 0] > 4.55  # the ball was pushed
    if isinstance(a, KinematicPaths):  # the same targets in the same order: the same bytes
        assert a.state().object_poses.tobytes() == b.state().object_poses.tobytes()
    with pytest.raises(ParameterError, match="positions"):
        engines.step_along(a, path[:, :, :2], turn)


def test_links_tear_past_their_break_force_and_stay_broken(engine):
    claims(engine, "tearing")
    mat = sm.Material(
        k=50.0, c=2.0, node_mass=0.1, spring_model="axial", collider_radius=0.2, break_force=5.0
    )
    for pull, breaks in ((3.0, False), (8.0, True)):
        sim = build(Scene(vertical_chain(2), mat, gravity=0.0), engine)
        sim.set_node_forces(np.array([[0, 0, 0], [0, 0, -pull]]))
        sim.step(300)
        assert sim.broken_links().tolist() == [breaks]
        z = sim.state().node_positions[1, 2]
        sim.step(50)
        if breaks:  # nothing holds the node now: it keeps accelerating away
            assert sim.state().node_positions[1, 2] < z - 0.5 * (pull / 0.1) * 0.5**2 * 0.5
        else:  # it rests at the spring's stretch pull / k
            assert z == pytest.approx(-1.0 - pull / 50.0, abs=2e-3)
