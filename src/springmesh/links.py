"""The force law of every link model, written once, vectorised over all links at once.

The oracle, the measurements and every engine that computes link forces itself use these
functions; nothing else in springmesh writes a force law. Each law gives, per link, the
energy, the force (the gradient of the energy with respect to the link's own variable) and a
positive semi-definite 3x3 Hessian block, so that an implicit solver can assemble a Newton
matrix that is never indefinite.

The models (see ../shared/reference/unity-original.md):

- Spring Joint, **axial**: E = 1/2 k (|d| - r)^2 on the link vector d = x_b - x_a, the
  textbook spring with rest length r.
- Spring Joint, **unity**: Unity's Spring Joint is PhysX's distance joint with auto-configured
  anchors, which coincide at the start. With the nodes' rotation frozen the spring acts on
  u = d - d0 (the link vector's change since the start) and only outside the range
  [lo, hi] = [min_distance - tolerance, max_distance + tolerance]:
  E = 1/2 k ((|u| - hi)_+^2 + (lo - |u|)_+^2). Both are a *range spring* on a vector w:
  axial is the range [r, r] on w = d.
- Configurable Joint (PhysX's D6 joint, anchors coincident at the start): a linear drive
  1/2 k |e|^2 on the anchor error e (the child's anchor in the parent's frame minus where it
  started), a soft linear limit 1/2 k_l sum_i (|e_i| - L)_+^2 per axis, and angular drives
  1/2 k_s |theta|^2 on the relative rotation vector theta (Unity's "X and YZ" drive with
  equal twist and swing stiffness, k_s = k r^2).

Dampers act on the rate of the same variable: along the link direction for the Spring Joint,
while its spring acts (PhysX's distance joint), and on every axis for the drives.

Each law is a scalar function compiled by numba (``range_spring_1``, ``axial_damper_1``,
``drive_1``, ``soft_limit_1``), which an engine's kernels call inside their own loops (msd);
the array functions here loop over the same scalars for the oracle and the measurements.
The original's strain-dependent coefficients and the tearing rule are here too
(``link_strain``, ``strain_coefficients``, ``torn``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit

from springmesh.material import Material
from springmesh.topology import Topology

# Spring models (the Material's spring_model) and the Configurable Joint.
MODELS = ("axial", "unity", "configurable")

_EPS = 1e-12
_EYE = np.eye(3)


@dataclasses.dataclass(frozen=True)
class Terms:
    """Per-link energy (M,), gradient (M, 3) with respect to the link variable, and PSD
    Hessian blocks (M, 3, 3) (None when not asked for)."""

    energy: np.ndarray
    grad: np.ndarray
    hess: np.ndarray | None


def _unit(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    length = np.linalg.norm(w, axis=1)
    return length, w / np.maximum(length, _EPS)[:, None]


# -- the laws, one link at a time -----------------------------------------------------------
# Written as scalar functions compiled by numba, so that an engine's kernels call the very
# same law inside their loops; the array functions below loop over them for everyone else.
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
    acts = upper | ((lo > 0.0) & (length <= lo))
    a = 1.0 if acts else 0.0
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


def angular_drive(theta: np.ndarray, k: float, hessian: bool = True) -> Terms:
    """The Configurable Joint's angular drives: E = 1/2 k |theta|^2 on the relative rotation
    vector theta (M, 3) [rad]; the gradient is the restoring torque's negative."""
    theta = np.asarray(theta, dtype=float)
    return linear_drive(theta, np.full(len(theta), float(k)), hessian)


# -- the facts the engines' builders share (each written here once) ------------------------
def sphere_inertia(mass: float, radius: float) -> float:
    """A solid sphere's moment of inertia, 2/5 m r^2 (a node's; PhysX's and MuJoCo's spheres)."""
    return 0.4 * mass * radius * radius


def box_inertia(mass: float, half: np.ndarray) -> np.ndarray:
    """(3,) principal moments of a solid box of half extents ``half``: m/3 (b^2 + c^2), ..."""
    h2 = np.asarray(half, float) ** 2
    return mass / 3.0 * np.array([h2[1] + h2[2], h2[0] + h2[2], h2[0] + h2[1]])


def node_inertia(material: Material, top: Topology) -> float:
    """A node's moment of inertia: its sphere's, of the material's radius."""
    return sphere_inertia(material.node_mass, material.radius(top))


def cj_limit(material: Material, top: Topology) -> float:
    """The Configurable Joint's soft linear limit L [m]: the material's, else one spacing."""
    return top.spacing if material.linear_limit is None else float(material.linear_limit)


def cj_limit_coefficients(material: Material, k, c):
    """The soft limit's spring and damper beyond L: limit_factor times the link's k and c."""
    return material.limit_factor * k, material.limit_factor * c


# -- the links of a mesh -------------------------------------------------------------------
def model_of(material: Material) -> str:
    """The link model a material's joints realise: "axial", "unity" or "configurable"."""
    return "configurable" if material.joint == "configurable" else material.spring_model


def spring_range(material: Material) -> tuple[float, float]:
    """[lo, hi] of Unity's Spring Joint: its distance range widened by the tolerance."""
    lo = max(0.0, material.min_distance - material.tolerance) if material.min_distance else 0.0
    return lo, material.max_distance + material.tolerance


def spring_terms(
    top: Topology,
    material: Material,
    positions: np.ndarray,
    model: str | None = None,
    hessian: bool = True,
) -> Terms:
    """The Spring Joint of every link of ``top`` at node ``positions``; the gradient is with
    respect to the link vector d = x_b - x_a (so the force on node b is -grad, on a +grad).
    ``model`` overrides the material's spring model ("axial" or "unity")."""
    model = model or material.spring_model
    k, _ = material.link_coefficients(top)
    d = link_vectors(top.links, positions)
    if model == "axial":
        r = top.rest_length
        return range_spring(d, r, r, k, hessian)
    lo, hi = spring_range(material)
    return range_spring(d - link_vectors(top.links, top.positions), lo, hi, k, hessian)


def link_vectors(links: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(M, 3) vector from each link's first node to its second."""
    p = np.asarray(positions)
    return p[links[:, 1]] - p[links[:, 0]]


def anchor_error(
    top: Topology,
    positions: np.ndarray,
    quaternions: np.ndarray | None = None,
) -> np.ndarray:
    """(M, 3) Configurable Joint anchor error e of every link, in the parent's (node b's)
    frame: where the child's (a's) centre is now minus where it started. ``quaternions``
    (N, 4) (w, x, y, z) of the nodes; None: every node unrotated."""
    a, b = top.links[:, 0], top.links[:, 1]
    rel = np.asarray(positions)[a] - np.asarray(positions)[b]
    if quaternions is not None:
        from scipy.spatial.transform import Rotation

        rel = Rotation.from_quat(np.asarray(quaternions)[b], scalar_first=True).inv().apply(rel)
    return rel - (top.positions[a] - top.positions[b])


def configurable_terms(
    top: Topology,
    material: Material,
    positions: np.ndarray,
    quaternions: np.ndarray | None = None,
    hessian: bool = True,
) -> Terms:
    """Linear drive plus soft limit of every Configurable Joint, gradients with respect to
    the anchor error e (see :func:`anchor_error`)."""
    k, c = material.link_coefficients(top)
    e = anchor_error(top, positions, quaternions)
    drive = linear_drive(e, k, hessian)
    lim = soft_limit(e, cj_limit(material, top), cj_limit_coefficients(material, k, c)[0], hessian)
    hess = None if not hessian else drive.hess + lim.hess
    return Terms(drive.energy + lim.energy, drive.grad + lim.grad, hess)


def static_force(
    top: Topology,
    material: Material,
    positions: np.ndarray,
    quaternions: np.ndarray | None = None,
    model: str | None = None,
) -> np.ndarray:
    """(M,) magnitude of each link's static (spring, not damper) force [N] at ``positions``."""
    model = model or model_of(material)
    if model == "configurable":
        terms = configurable_terms(top, material, positions, quaternions, hessian=False)
    else:
        terms = spring_terms(top, material, positions, model, hessian=False)
    return np.linalg.norm(terms.grad, axis=1)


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
def _strains(w, rest, stretch, out):
    for i in range(w.shape[0]):
        out[i] = strain_1(w[i, 0], w[i, 1], w[i, 2], rest[i], stretch)


def link_strain(
    top: Topology,
    material: Material,
    positions: np.ndarray,
    quaternions: np.ndarray | None = None,
) -> np.ndarray:
    """(M,) strain of each link (:func:`strain_1`): axial (|d| - r) / r; unity |d - d0| / r
    (the anchors' separation); configurable |e| / r (the anchor error)."""
    r = np.ascontiguousarray(top.rest_length, dtype=float)
    model = model_of(material)
    if model == "axial":
        w = link_vectors(top.links, positions)
    elif model == "unity":
        w = link_vectors(top.links, positions) - link_vectors(top.links, top.positions)
    else:
        w = anchor_error(top, positions, quaternions)
    out = np.empty(len(r))
    _strains(np.ascontiguousarray(w, dtype=float), r, model == "axial", out)
    return out


def strain_coefficients(
    k0: np.ndarray, c0: np.ndarray, strain: np.ndarray, material: Material
) -> tuple[np.ndarray, np.ndarray]:
    """The original's strain-dependent coefficients (:func:`strain_coefficients_1`), k and c
    of every link (alpha, beta: the material's strain_stiffening and strain_damping)."""
    a, b = material.strain_stiffening, material.strain_damping
    return strain_coefficients_1(k0, c0, strain, a, b)


def torn(
    top: Topology,
    material: Material,
    positions: np.ndarray,
    quaternions: np.ndarray | None = None,
) -> np.ndarray:
    """(M,) bool: the links whose strain passes ``break_strain`` or whose static force passes
    ``break_force`` at ``positions`` (none if the material does not tear)."""
    out = np.zeros(top.n_links, bool)
    if material.break_strain is not None:
        out |= link_strain(top, material, positions, quaternions) > material.break_strain
    if material.break_force is not None:
        out |= static_force(top, material, positions, quaternions) > material.break_force
    return out
