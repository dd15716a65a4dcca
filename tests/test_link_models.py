"""The link models of ``springmesh.links``: each one's gradient is its energy's slope (with
respect to translations and left rotations), its Hessian blocks are PSD, its dampers are the
rates of its own variables, and a new model is one object and a registration."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import springmesh as sm
from springmesh import links, oracle
from springmesh.scene import Scene
from tests.helpers import vertical_chain

MATERIALS = {
    "axial": sm.Material(spring_model="axial"),
    "unity": sm.Material(spring_model="unity", min_distance=0.05, max_distance=0.1, tolerance=0.01),
    "configurable": sm.Material(joint="configurable", linear_limit=0.05),
    "configurable-frozen": sm.Material(joint="configurable", freeze_rotation=True),
}


def _state(top, seed: int, amplitude: float):
    rng = np.random.default_rng(seed)
    p = top.positions + amplitude * rng.standard_normal(top.positions.shape)
    turn = Rotation.from_rotvec(0.5 * rng.standard_normal((top.n_nodes, 3)))
    return p, turn.as_quat(scalar_first=True), rng


def _turned(q, node, d):
    out = q.copy()
    out[node] = (Rotation.from_rotvec(d) * Rotation.from_quat(q[node], scalar_first=True)).as_quat(
        scalar_first=True
    )
    return out


@settings(max_examples=15, deadline=None)
@given(st.sampled_from(sorted(MATERIALS)), st.integers(0, 2**31), st.floats(0.01, 0.3))
def test_gradient_is_the_energy_slope_and_the_hessian_is_psd(name, seed, amplitude):
    top = sm.grid((2, 2))
    model = links.model(top, MATERIALS[name])
    p, q, _ = _state(top, seed, amplitude)
    t = model.terms(p, q)
    ends = 4 if model.rotates else 2
    assert t.grad.shape == (top.n_links, ends, 3)
    assert t.hess.shape == (top.n_links, 3 * ends, 3 * ends)
    assert np.linalg.eigvalsh(t.hess).min() >= -1e-9 * model.k.max()

    def energy(p_, q_):
        return model.terms(p_, q_, hessian=False).energy

    h = 1e-6
    num = np.zeros_like(t.grad)
    a, b = top.links.T
    for li in range(top.n_links):
        for end, node in enumerate([a[li], b[li], a[li], b[li]][:ends]):
            for ax in range(3):
                d = np.zeros(3)
                d[ax] = h
                if end < 2:
                    up, down = p.copy(), p.copy()
                    up[node] += d
                    down[node] -= d
                    num[li, end, ax] = (energy(up, q)[li] - energy(down, q)[li]) / (2 * h)
                else:
                    up, down = _turned(q, node, d), _turned(q, node, -d)
                    num[li, end, ax] = (energy(p, up)[li] - energy(p, down)[li]) / (2 * h)
    # the soft limit and the range's bounds are kinks: the slope is one-sided within h
    np.testing.assert_allclose(t.grad, num, atol=1e-5 * max(1.0, float(np.abs(t.grad).max())))


@pytest.mark.parametrize("name", sorted(MATERIALS))
def test_dampers_act_on_the_rate_of_the_laws_variable(name):
    top = sm.grid((2, 2))
    model = links.model(top, MATERIALS[name])
    p, q, rng = _state(top, 3, 0.05)
    v = rng.standard_normal((top.n_nodes, 3))
    w = rng.standard_normal((top.n_nodes, 3))
    d = model.dampers(p, q, v, w)
    ends = 4 if model.rotates else 2
    a, b = top.links.T
    u = np.concatenate([v[a], v[b], w[a], w[b]][:ends], axis=1)
    # linear in the velocities, with a PSD Jacobian, and dissipating f . u >= 0
    np.testing.assert_allclose(d.grad.reshape(len(a), -1), np.einsum("mij,mj->mi", d.hess, u))
    assert np.linalg.eigvalsh(d.hess).min() >= -1e-9
    np.testing.assert_allclose(d.energy, np.einsum("mi,mi->m", d.grad.reshape(len(a), -1), u))
    assert (d.energy >= -1e-12).all()
    # the variable's rate, by finite differences along the motion
    dt = 1e-6

    def moved(s):
        turn = Rotation.from_rotvec(s * dt * w) * Rotation.from_quat(q, scalar_first=True)
        return model.variable(p + s * dt * v, turn.as_quat(scalar_first=True))[0]

    rate = (moved(1.0) - moved(-1.0)) / (2 * dt)
    if isinstance(model, links.ConfigurableJoint):
        # c on every axis of e's rate (the limit's c_l beyond it): J^T C rate = the force
        e = model.variable(p, q)[0]
        coef = model.c[:, None] + model.cl[:, None] * (np.abs(e) > model.limit)
        jac = model._jacobian(*model._frames(p, q)[:2])
        want = np.einsum("mij,mi->mj", jac, coef * rate)
        if model.rotates:
            rel = w[a] - w[b]
            want[:, 6:9] += model.cs * rel
            want[:, 9:12] -= model.cs * rel
    else:
        w_vec = model.variable(p)[0]
        n = w_vec / np.linalg.norm(w_vec, axis=1)[:, None]
        acts = links.spring_acts_1(np.linalg.norm(w_vec, axis=1), model.lo, model.hi)
        f = (model.c * acts * np.einsum("mi,mi->m", rate, n))[:, None] * n
        want = np.concatenate([-f, f], axis=1)
    np.testing.assert_allclose(d.grad.reshape(len(a), -1), want, rtol=1e-5, atol=1e-6)


def test_the_model_is_resolved_from_the_material_once():
    top = sm.grid((3, 3))
    mat = sm.Material(joint="configurable", k=20.0, c=2.0, limit_factor=5.0)
    m = links.model(top, mat)
    k, c = mat.link_coefficients(top)
    np.testing.assert_array_equal(m.k, k)
    np.testing.assert_array_equal(m.kl, 5.0 * k)
    assert m.limit == top.spacing
    assert (m.ks, m.cs) == mat.angular_coefficients(top)
    assert m.node_inertia == pytest.approx(0.4 * mat.node_mass * top.spacing**2)
    assert m.rotates and not links.model(top, mat.replace(freeze_rotation=True)).rotates
    assert m.stiffest() == pytest.approx(np.sqrt(2) * 20.0)
    unity = links.model(top, sm.Material(tolerance=0.03))
    np.testing.assert_allclose(
        [unity.lo, unity.hi], [np.zeros(top.n_links), np.full(top.n_links, 0.03)]
    )
    with pytest.raises(sm.ParameterError, match="link model"):
        links.model(top, mat, "hinge")


@dataclasses.dataclass(frozen=True, eq=False)
class StiffeningSpring(links.AxialSpring):
    """A test model: E = 1/2 k u^2 + 1/4 k3 u^4 on the stretch u = |d| - r (k3 = 100 k)."""

    name = "stiffening"

    def terms(self, positions, quaternions=None, hessian=True):
        w, _ = self.variable(positions)
        length = np.linalg.norm(w, axis=1)
        n = w / length[:, None]
        u = length - self.rest
        k3 = 100.0 * self.k
        f = self.k * u + k3 * u**3
        grad = np.stack([-f[:, None] * n, f[:, None] * n], axis=1)
        hess = None
        if hessian:
            axial = (self.k + 3 * k3 * u**2)[:, None, None] * n[:, :, None] * n[:, None, :]
            side = np.clip(f / length, 0, None)[:, None, None] * (
                np.eye(3) - n[:, :, None] * n[:, None, :]
            )
            block = axial + side
            hess = np.block([[block, -block], [-block, block]])
        return links.LinkTerms(0.5 * self.k * u**2 + 0.25 * k3 * u**4, grad, hess)


def test_a_new_link_model_is_one_object_and_a_registration(monkeypatch):
    monkeypatch.setitem(links.MODELS, StiffeningSpring.name, StiffeningSpring)
    # a hanging chain: link j carries the weight of the nodes below it, T = k u + k3 u^3
    n, mass, k = 4, 0.2, 50.0
    top = vertical_chain(n + 1)  # node 0 held, n hanging
    mat = sm.Material(k=k, node_mass=mass, node_gravity=True, freeze_rotation=True)
    res = oracle.solve(Scene(top, mat), spring_model="stiffening")
    assert res.model == "stiffening"
    stretch = -np.diff(res.positions[:, 2]) - 1.0
    below = np.arange(n, 0, -1) * mass * 9.81
    np.testing.assert_allclose(k * stretch + 100 * k * stretch**3, below, rtol=1e-7)
    # and the measurements read it too: each link's static force is its tension
    model = links.model(top, mat, "stiffening")
    np.testing.assert_allclose(model.static_force(res.positions), below, rtol=1e-7)


@settings(max_examples=4, deadline=None)
@given(st.integers(0, 2**31))
def test_the_configurable_joints_exact_hessian_is_the_energys_second_derivative(seed):
    # pulled back by R <- exp(delta) R: what makes the oracle's Newton converge quadratically
    top = sm.grid((1, 1))
    model = links.model(top, sm.Material(joint="configurable", linear_limit=10.0))
    p, q, _ = _state(top, seed, 0.1)
    hess = model.terms(p, q, hessian="exact").hess
    a, b = top.links.T

    def energy(li, dofs):
        p_, q_ = p.copy(), q.copy()
        p_[a[li]] += dofs[0:3]
        p_[b[li]] += dofs[3:6]
        q_ = _turned(_turned(q_, a[li], dofs[6:9]), b[li], dofs[9:12])
        return model.terms(p_, q_, hessian=False).energy[li]

    h = 1e-4
    for li in range(top.n_links):
        num = np.zeros((12, 12))
        for i in range(12):
            for j in range(12):
                di, dj = np.eye(12)[i] * h, np.eye(12)[j] * h
                num[i, j] = (
                    energy(li, di + dj) - energy(li, di - dj) - energy(li, dj - di)
                    + energy(li, -di - dj)
                ) / (4 * h * h)  # fmt: skip
        np.testing.assert_allclose(hess[li], num, atol=1e-4 * np.abs(num).max())
    psd = model.terms(p, q).hess
    assert np.linalg.eigvalsh(psd).min() >= -1e-9 * model.k.max()
