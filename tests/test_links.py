"""The force laws of ``springmesh.links``: closed forms, gradients, PSD Hessians."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import springmesh as sm
from springmesh import links, measure

vectors = arrays(np.float64, (5, 3), elements=st.floats(-3, 3))
bounds = st.tuples(st.floats(0, 2), st.floats(0, 2)).map(sorted)


def _numeric_grad(energy, w, rel=1e-6):
    """Central differences, the step scaled to each vector's length: near the origin the
    direction w/|w| turns within a fixed step (found by hypothesis: |w| = 1.06e-4 with a
    step of 1e-6 gave a 1.7e-5 truncation error)."""
    g = np.zeros_like(w)
    for i in range(w.shape[0]):
        h = rel * max(float(np.linalg.norm(w[i])), 1e-2)
        for j in range(3):
            d = np.zeros_like(w)
            d[i, j] = h
            g[i, j] = (energy(w + d)[i] - energy(w - d)[i]) / (2 * h)
    return g


@settings(max_examples=60, deadline=None)
@given(vectors, bounds, st.floats(0.1, 100))
@example(np.full((5, 3), 6.10351562e-05), [1.0, 1.0], 1.0)  # |w| just clear of the origin
def test_range_spring_gradient_is_the_energy_slope_and_hessian_is_psd(w, lohi, k):
    lo, hi = lohi
    t = links.range_spring(w, lo, hi, k)
    length = np.linalg.norm(w, axis=1)
    near_kink = (np.abs(length - hi) < 1e-4) | (np.abs(length - lo) < 1e-4) | (length < 1e-4)
    num = _numeric_grad(lambda x: links.range_spring(x, lo, hi, k, hessian=False).energy, w)
    np.testing.assert_allclose(t.grad[~near_kink], num[~near_kink], atol=1e-5)
    eig = np.linalg.eigvalsh(t.hess)
    assert eig.min() >= -1e-9 * k
    inside = (length > lo + 1e-9) & (length < hi - 1e-9)
    assert np.all(t.energy[inside] == 0) and np.all(t.grad[inside] == 0)


def test_axial_spring_has_k_along_the_link_at_rest():
    w = np.array([[2.0, 0, 0]])
    t = links.range_spring(w, 2.0, 2.0, 5.0)
    assert t.energy[0] == 0
    np.testing.assert_allclose(t.hess[0], np.diag([5.0, 0, 0]))
    stretched = links.range_spring(np.array([[2.5, 0, 0]]), 2.0, 2.0, 5.0)
    np.testing.assert_allclose(stretched.grad[0], [2.5, 0, 0])  # k (L - r) n
    np.testing.assert_allclose(stretched.hess[0], np.diag([5.0, 5.0 * 0.2, 5.0 * 0.2]))


def test_zero_range_spring_is_linear():
    w = np.array([[0.0, 0, 0], [0.3, -0.4, 0]])
    t = links.range_spring(w, 0.0, 0.0, 4.0)
    np.testing.assert_allclose(t.grad, 4.0 * w)
    np.testing.assert_allclose(t.hess, np.broadcast_to(4.0 * np.eye(3), (2, 3, 3)))


def test_soft_limit_acts_per_axis_beyond_the_limit():
    e = np.array([[0.5, -1.5, 2.0]])
    t = links.soft_limit(e, 1.0, 10.0)
    np.testing.assert_allclose(t.grad[0], [0.0, -5.0, 10.0])
    np.testing.assert_allclose(np.diag(t.hess[0]), [0.0, 10.0, 10.0])
    assert t.energy[0] == pytest.approx(0.5 * 10 * (0.25 + 1.0))


def test_damper_acts_along_the_link_only_while_active():
    w = np.array([[1.0, 0, 0], [0, 2.0, 0]])
    rate = np.array([[0.5, 0.7, 0], [0.1, -1.0, 0.3]])
    f, jac = links.axial_damper(w, rate, 3.0, active=np.array([True, False]))
    np.testing.assert_allclose(f, [[1.5, 0, 0], [0, 0, 0]])
    np.testing.assert_allclose(jac[0], np.diag([3.0, 0, 0]))


def test_link_forces_by_model_include_unity_tolerance():
    top = sm.grid((1, 1))
    p = top.positions.copy()
    p[1, 0] += 0.1  # node 1 moves 0.1 along x: the x link (0, 1) stretches by 0.1
    x_link = np.flatnonzero((top.links == [0, 1]).all(axis=1))[0]
    mat = sm.Material(k=10.0)
    axial = measure.link_forces(top, mat, p, model="axial")
    assert axial[x_link] == pytest.approx(1.0)
    assert axial.max() == pytest.approx(np.sqrt(2) * 10 * (np.hypot(1.1, 1) - np.sqrt(2)))
    unity = measure.link_forces(top, mat, p)  # the material's own model, tolerance 0.025
    assert unity[x_link] == pytest.approx(10 * (0.1 - 0.025))
    untouched = ~(top.links == 1).any(axis=1)
    assert np.all(unity[untouched] == 0) and np.all(unity[~untouched] > 0)
    cj = measure.link_forces(top, mat.replace(joint="configurable"), p)
    assert cj[x_link] == pytest.approx(1.0)  # the linear drive, well inside the limit


def test_anchor_error_follows_the_parent_rotation():
    top = sm.grid((1, 1))
    q = np.tile([1.0, 0, 0, 0], (top.n_nodes, 1))
    e0 = links.anchor_error(top, top.positions, q)
    np.testing.assert_allclose(e0, 0, atol=1e-12)
    # Rotate every node 90 degrees about z without moving it: in the parents' frames the
    # children have moved, so the drives pull.
    q[:] = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]
    e = links.anchor_error(top, top.positions, q)
    assert np.linalg.norm(e, axis=1).min() > 0.5


def test_link_strain_by_model_and_tearing():
    top = sm.grid((1, 1))
    p = top.positions.copy()
    p[1, 0] += 0.1  # node 1 moves 0.1 along x
    x_link = np.flatnonzero((top.links == [0, 1]).all(axis=1))[0]
    r = top.rest_length[x_link]
    axial = links.link_strain(top, sm.Material(spring_model="axial"), p)
    assert axial[x_link] == pytest.approx(0.1 / r)
    unity = links.link_strain(top, sm.Material(spring_model="unity"), p)
    assert unity[x_link] == pytest.approx(0.1 / r)
    cj = links.link_strain(top, sm.Material(joint="configurable"), p)
    assert cj[x_link] == pytest.approx(0.1 / r)
    k, c = links.strain_coefficients(
        np.array([10.0]), np.array([1.0]), np.array([0.5]),
        sm.Material(strain_stiffening=4.0, strain_damping=2.0),
    )  # fmt: skip
    assert k[0] == pytest.approx(10 + (0.5 * 4) ** 2) and c[0] == pytest.approx(1 + 1.0)
    mat = sm.Material(spring_model="axial", break_strain=0.05 / r)
    t = links.torn(top, mat, p)
    np.testing.assert_array_equal(t, links.link_strain(top, mat, p) > 0.05 / r)
    assert t[x_link] and not t.all()
    by_force = links.torn(top, sm.Material(spring_model="axial", break_force=0.5), p)
    np.testing.assert_array_equal(by_force, links.static_force(top, mat, p, model="axial") > 0.5)
    assert not links.torn(top, sm.Material(), p).any()


def test_the_shared_facts_of_the_builders():
    from springmesh.material import Material
    from springmesh.topology import grid

    assert links.sphere_inertia(2.0, 0.5) == pytest.approx(0.2)  # 2/5 m r^2
    np.testing.assert_allclose(links.box_inertia(6.0, np.full(3, 0.5)), [1.0, 1.0, 1.0])  # m a^2/6
    np.testing.assert_allclose(links.box_inertia(3.0, [1.0, 0.0, 0.0]), [0.0, 1.0, 1.0])
    top = grid((4, 4), (2.0, 2.0))
    assert links.cj_limit(Material(), top) == top.spacing
    assert links.cj_limit(Material(linear_limit=0.1), top) == 0.1
    kl, cl = links.cj_limit_coefficients(
        Material(limit_factor=4.0), np.array([2.0]), np.array([0.5])
    )
    assert kl[0] == 8.0 and cl[0] == 2.0
    m = Material(node_mass=0.5, collider_radius=0.2)
    assert links.node_inertia(m, top) == pytest.approx(0.4 * 0.5 * 0.04)
