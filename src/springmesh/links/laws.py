"""The force laws of the links, written once: each a scalar function compiled by numba.

An engine's kernels call these very functions inside their own loops (msd); the array forms
below loop over the same scalars for the link models (``links.models``), the oracle and the
measurements. Nothing else in springmesh writes a force law. Each law gives the energy, the
force (the gradient of the energy with respect to the law's own variable) and a positive
semi-definite 3x3 Hessian block, so that an implicit solver can assemble a Newton matrix that
is never indefinite.

- ``range_spring_1``: a spring on the length of a vector w that acts only outside [lo, hi]
  (PhysX's distance joint); the axial spring is the range [r, r].
- ``spring_acts_1``: where a range spring acts, the rule its damper follows.
- ``axial_damper_1``: damping along w of a rate.
- ``drive_1``: 1/2 k |e|^2 (the Configurable Joint's linear and angular drives).
- ``soft_limit_1``: 1/2 k sum_i (|e_i| - L)_+^2 per axis (its soft linear limit).
- ``strain_1``, ``strain_coefficients_1``: the original's strain-dependent coefficients.

This file is compiled into msd's whole step (its cache digest reads it): the link models,
which only call it, live in ``links.models`` so that editing them recompiles nothing.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit

from springmesh.material import Material

_EPS = 1e-12
_EYE = np.eye(3)


@dataclasses.dataclass(frozen=True)
class Terms:
    """Per-link energy (M,), gradient (M, 3) with respect to the link variable, and PSD
    Hessian blocks (M, 3, 3) (None when not asked for)."""

    energy: np.ndarray
    grad: np.ndarray
    hess: np.ndarray | None


# -- the laws, one link at a time -----------------------------------------------------------
# Written as scalar functions compiled by numba, so that an engine's kernels call the very
# same law inside their loops; the array functions below loop over them for everyone else.
@njit(cache=True, inline="always")
def spring_acts_1(length: float, lo: float, hi: float) -> bool:
    """Whether a range spring of this length acts: at or beyond its upper bound, or at or
    below a lower bound above 0 (a lower bound of 0 never acts). Its damper follows it."""
    return (length >= hi) | ((lo > 0.0) & (length <= lo))


@njit(cache=True, inline="always")
def range_spring_1(wx: float, wy: float, wz: float, lo: float, hi: float, k: float):
    """One range spring on w: (energy, gradient (3), Hessian xx, xy, xz, yy, yz, zz)."""
    length = math.sqrt(wx * wx + wy * wy + wz * wz)
    inv = 1.0 / max(length, _EPS)
    nx, ny, nz = wx * inv, wy * inv, wz * inv
    excess = max(length - hi, 0.0) - max(lo - length, 0.0)  # > 0 pulls the ends together
    f = k * excess
    # At a bound the one-sided curvature is taken (the stiffer side); an axial spring
    # (lo = hi = r) at rest thus keeps k n n^T. A lower bound of 0 never acts. The exact
    # transverse curvature k (1 - bound/|w|) is clamped at 0 (a compressed spring) to stay PSD.
    # (Selects, not branches: the engines' loops over links then compile to vector code.)
    upper = length >= hi
    a = 1.0 if spring_acts_1(length, lo, hi) else 0.0
    t = a * max(1.0 - (hi if upper else lo) * inv, 0.0)
    s, d = k * (a - t), k * t  # H = k (a n n^T + t (I - n n^T))
    return (
        0.5 * k * excess * excess,
        f * nx, f * ny, f * nz,
        s * nx * nx + d, s * nx * ny, s * nx * nz, s * ny * ny + d, s * ny * nz, s * nz * nz + d,
    )  # fmt: skip


@njit(cache=True, inline="always")
def axial_damper_1(wx: float, wy: float, wz: float, rx: float, ry: float, rz: float, c: float):
    """Damping along w of the rate r: (force (3), Jacobian xx, xy, xz, yy, yz, zz) = c n n^T."""
    inv = 1.0 / max(math.sqrt(wx * wx + wy * wy + wz * wz), _EPS)
    nx, ny, nz = wx * inv, wy * inv, wz * inv
    f = c * (rx * nx + ry * ny + rz * nz)
    return (
        f * nx, f * ny, f * nz,
        c * nx * nx, c * nx * ny, c * nx * nz, c * ny * ny, c * ny * nz, c * nz * nz,
    )  # fmt: skip


@njit(cache=True)
def _range_springs(w, lo, hi, k, energy, grad, hess):
    for i in range(w.shape[0]):
        r = range_spring_1(w[i, 0], w[i, 1], w[i, 2], lo[i], hi[i], k[i])
        energy[i] = r[0]
        grad[i, 0], grad[i, 1], grad[i, 2] = r[1], r[2], r[3]
        _sym_into(hess, i, r[4], r[5], r[6], r[7], r[8], r[9])


@njit(cache=True)
def _axial_dampers(w, rate, c, force, jac):
    for i in range(w.shape[0]):
        r = axial_damper_1(w[i, 0], w[i, 1], w[i, 2], rate[i, 0], rate[i, 1], rate[i, 2], c[i])
        force[i, 0], force[i, 1], force[i, 2] = r[0], r[1], r[2]
        _sym_into(jac, i, r[3], r[4], r[5], r[6], r[7], r[8])


@njit(cache=True, inline="always")
def _sym_into(out, i, xx, xy, xz, yy, yz, zz):
    out[i, 0, 0], out[i, 0, 1], out[i, 0, 2] = xx, xy, xz
    out[i, 1, 0], out[i, 1, 1], out[i, 1, 2] = xy, yy, yz
    out[i, 2, 0], out[i, 2, 1], out[i, 2, 2] = xz, yz, zz


def _per_link(value, m: int) -> np.ndarray:
    return np.ascontiguousarray(np.broadcast_to(np.asarray(value, dtype=float), m))


def range_spring(
    w: np.ndarray, lo: np.ndarray, hi: np.ndarray, k: np.ndarray, hessian: bool = True
) -> Terms:
    """A spring on the length of vector w that acts only outside [lo, hi] (PhysX's distance
    joint): E = 1/2 k ((|w| - hi)_+^2 + (lo - |w|)_+^2).

    The exact Hessian is k [n n^T active + (1 - bound/|w|) (I - n n^T)]; its transverse part is
    clamped at 0 where negative (a compressed spring), which keeps every block PSD.
    """
    w = np.ascontiguousarray(w, dtype=float).reshape(-1, 3)
    m = len(w)
    energy, grad, hess = np.empty(m), np.empty((m, 3)), np.empty((m, 3, 3))
    _range_springs(w, _per_link(lo, m), _per_link(hi, m), _per_link(k, m), energy, grad, hess)
    return Terms(energy, grad, hess if hessian else None)


def axial_damper(
    w: np.ndarray, rate: np.ndarray, c: np.ndarray, active: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Damping along the link: force c (rate . n) n on the link variable (M, 3) and its
    Jacobian with respect to the rate, c n n^T (M, 3, 3) (zero where not ``active``)."""
    w = np.ascontiguousarray(w, dtype=float).reshape(-1, 3)
    m = len(w)
    c = _per_link(c, m)
    if active is not None:
        c = np.where(active, c, 0.0)
    force, jac = np.empty((m, 3)), np.empty((m, 3, 3))
    _axial_dampers(w, np.ascontiguousarray(rate, dtype=float).reshape(-1, 3), c, force, jac)
    return force, jac


@njit(cache=True, inline="always")
def drive_1(ex: float, ey: float, ez: float, k: float):
    """A drive 1/2 k |e|^2 on e (the Configurable Joint's linear drive on the anchor error, its
    angular drive on the relative rotation vector): (energy, gradient (3)); Hessian k I."""
    return 0.5 * k * (ex * ex + ey * ey + ez * ez), k * ex, k * ey, k * ez


@njit(cache=True, inline="always")
def soft_limit_1(ex: float, ey: float, ez: float, limit: float, k: float):
    """The soft linear limit per axis, 1/2 k sum_i (|e_i| - limit)_+^2: (energy, gradient (3),
    and per axis 1.0 where it acts, else 0.0: its Hessian is k diag(acts))."""
    px, py, pz = max(abs(ex) - limit, 0.0), max(abs(ey) - limit, 0.0), max(abs(ez) - limit, 0.0)
    return (
        0.5 * k * (px * px + py * py + pz * pz),
        k * math.copysign(px, ex), k * math.copysign(py, ey), k * math.copysign(pz, ez),
        1.0 if px > 0.0 else 0.0, 1.0 if py > 0.0 else 0.0, 1.0 if pz > 0.0 else 0.0,
    )  # fmt: skip


@njit(cache=True)
def _drives(e, k, energy, grad):
    for i in range(e.shape[0]):
        r = drive_1(e[i, 0], e[i, 1], e[i, 2], k[i])
        energy[i], grad[i, 0], grad[i, 1], grad[i, 2] = r


@njit(cache=True)
def _soft_limits(e, limit, k, energy, grad, acts):
    for i in range(e.shape[0]):
        r = soft_limit_1(e[i, 0], e[i, 1], e[i, 2], limit, k[i])
        energy[i], grad[i, 0], grad[i, 1], grad[i, 2] = r[0], r[1], r[2], r[3]
        acts[i, 0], acts[i, 1], acts[i, 2] = r[4], r[5], r[6]


def linear_drive(e: np.ndarray, k: np.ndarray, hessian: bool = True) -> Terms:
    """The Configurable Joint's linear drives: E = 1/2 k |e|^2 on the anchor error e."""
    e = np.ascontiguousarray(e, dtype=float).reshape(-1, 3)
    k = _per_link(k, len(e))
    energy, grad = np.empty(len(e)), np.empty((len(e), 3))
    _drives(e, k, energy, grad)
    return Terms(energy, grad, k[:, None, None] * _EYE if hessian else None)


def soft_limit(e: np.ndarray, limit: float, k: np.ndarray, hessian: bool = True) -> Terms:
    """The Configurable Joint's soft linear limit, per axis of the joint frame:
    E = 1/2 k sum_i (|e_i| - limit)_+^2."""
    e = np.ascontiguousarray(e, dtype=float).reshape(-1, 3)
    k = _per_link(k, len(e))
    energy, grad, acts = np.empty(len(e)), np.empty((len(e), 3)), np.empty((len(e), 3))
    _soft_limits(e, float(limit), k, energy, grad, acts)
    hess = k[:, None, None] * acts[:, :, None] * _EYE if hessian else None
    return Terms(energy, grad, hess)


def soft_limit_acts(e: np.ndarray, limit: float) -> np.ndarray:
    """(M, 3) bool: the axes on which the soft limit acts (its damper's too)."""
    e = np.ascontiguousarray(e, dtype=float).reshape(-1, 3)
    energy, grad, acts = np.empty(len(e)), np.empty((len(e), 3)), np.empty((len(e), 3))
    _soft_limits(e, float(limit), np.ones(len(e)), energy, grad, acts)
    return acts > 0.0


def angular_drive(theta: np.ndarray, k: float, hessian: bool = True) -> Terms:
    """The Configurable Joint's angular drives: E = 1/2 k |theta|^2 on the relative rotation
    vector theta (M, 3) [rad]; the gradient is the restoring torque's negative."""
    theta = np.asarray(theta, dtype=float)
    return linear_drive(theta, np.full(len(theta), float(k)), hessian)


# -- strain-dependent links and tearing (the original's stiffening material) ------------------
@njit(cache=True, inline="always")
def strain_1(wx: float, wy: float, wz: float, rest: float, stretch: bool) -> float:
    """A link's strain from its law's variable w over its rest length: where the law acts on
    the link vector itself (``stretch``: axial springs) (|w| - rest) / rest, else (unity: the
    anchors' separation; configurable: the anchor error) |w| / rest."""
    length = math.sqrt(wx * wx + wy * wy + wz * wz)
    return (length - rest) / rest if stretch else length / rest


@njit(cache=True, inline="always")
def strain_coefficients_1(k0: float, c0: float, strain: float, alpha: float, beta: float):
    """The original's strain-dependent coefficients: k0 + (strain alpha)^2, c0 + (strain beta)^2."""
    return k0 + (strain * alpha) ** 2, c0 + (strain * beta) ** 2


@njit(cache=True)
def strains(w, rest, stretch, out):
    """out[i] = strain_1 of link i's variable w[i]."""
    for i in range(w.shape[0]):
        out[i] = strain_1(w[i, 0], w[i, 1], w[i, 2], rest[i], stretch)


def strain_coefficients(
    k0: np.ndarray, c0: np.ndarray, strain: np.ndarray, material: Material
) -> tuple[np.ndarray, np.ndarray]:
    """The original's strain-dependent coefficients (:func:`strain_coefficients_1`), k and c
    of every link (alpha, beta: the material's strain_stiffening and strain_damping)."""
    a, b = material.strain_stiffening, material.strain_damping
    return strain_coefficients_1(k0, c0, strain, a, b)
