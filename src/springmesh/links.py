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
"""

from __future__ import annotations

import dataclasses

import numpy as np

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


def range_spring(
    w: np.ndarray, lo: np.ndarray, hi: np.ndarray, k: np.ndarray, hessian: bool = True
) -> Terms:
    """A spring on the length of vector w that acts only outside [lo, hi] (PhysX's distance
    joint): E = 1/2 k ((|w| - hi)_+^2 + (lo - |w|)_+^2).

    The exact Hessian is k [n n^T active + (1 - bound/|w|) (I - n n^T)]; its transverse part is
    clamped at 0 where negative (a compressed spring), which keeps every block PSD.
    """
    w = np.asarray(w, dtype=float)
    k = np.broadcast_to(np.asarray(k, dtype=float), len(w))
    lo = np.broadcast_to(np.asarray(lo, dtype=float), len(w))
    hi = np.broadcast_to(np.asarray(hi, dtype=float), len(w))
    length, n = _unit(w)
    over = np.clip(length - hi, 0.0, None)
    under = np.clip(lo - length, 0.0, None)
    excess = over - under  # signed: > 0 pulls the ends together
    energy = 0.5 * k * excess**2
    # A spring with hi == 0 at |w| == 0 has grad k w == 0 whatever n is: no special case.
    grad = (k * excess)[:, None] * n
    if not hessian:
        return Terms(energy, grad, None)
    # At a bound the one-sided curvature is taken (the stiffer side); an axial spring
    # (lo = hi = r) at rest thus keeps k n n^T. A lower bound of 0 never acts.
    active = (length >= hi) | ((lo > 0) & (length <= lo))
    bound = np.where(length >= hi, hi, lo)
    # hi == 0 at |w| == 0: 1 - 0/eps = 1, the Hessian k I of E = 1/2 k |w|^2.
    trans = np.where(active, np.clip(1.0 - bound / np.maximum(length, _EPS), 0.0, None), 0.0)
    nn = n[:, :, None] * n[:, None, :]
    hess = k[:, None, None] * (nn * active[:, None, None] + trans[:, None, None] * (_EYE - nn))
    return Terms(energy, grad, hess)


def axial_damper(
    w: np.ndarray, rate: np.ndarray, c: np.ndarray, active: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Damping along the link: force c (rate . n) n on the link variable (M, 3) and its
    Jacobian with respect to the rate, c n n^T (M, 3, 3) (zero where not ``active``)."""
    _, n = _unit(np.asarray(w, dtype=float))
    c = np.broadcast_to(np.asarray(c, dtype=float), len(n))
    if active is not None:
        c = np.where(active, c, 0.0)
    along = np.einsum("ij,ij->i", n, rate)
    return (c * along)[:, None] * n, c[:, None, None] * (n[:, :, None] * n[:, None, :])


def linear_drive(e: np.ndarray, k: np.ndarray, hessian: bool = True) -> Terms:
    """The Configurable Joint's linear drives: E = 1/2 k |e|^2 on the anchor error e."""
    e = np.asarray(e, dtype=float)
    k = np.broadcast_to(np.asarray(k, dtype=float), len(e))
    energy = 0.5 * k * np.einsum("ij,ij->i", e, e)
    hess = k[:, None, None] * _EYE if hessian else None
    return Terms(energy, k[:, None] * e, hess)


def soft_limit(e: np.ndarray, limit: float, k: np.ndarray, hessian: bool = True) -> Terms:
    """The Configurable Joint's soft linear limit, per axis of the joint frame:
    E = 1/2 k sum_i (|e_i| - limit)_+^2."""
    e = np.asarray(e, dtype=float)
    k = np.broadcast_to(np.asarray(k, dtype=float), len(e))
    excess = np.clip(np.abs(e) - limit, 0.0, None)
    energy = 0.5 * k * (excess**2).sum(axis=1)
    grad = k[:, None] * np.sign(e) * excess
    hess = None
    if hessian:
        hess = k[:, None, None] * (excess > 0)[:, :, None] * _EYE
    return Terms(energy, grad, hess)


def angular_drive(theta: np.ndarray, k: float, hessian: bool = True) -> Terms:
    """The Configurable Joint's angular drives: E = 1/2 k |theta|^2 on the relative rotation
    vector theta (M, 3) [rad]; the gradient is the restoring torque's negative."""
    theta = np.asarray(theta, dtype=float)
    kk = np.full(len(theta), float(k))
    return linear_drive(theta, kk, hessian)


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
    k, _ = material.link_coefficients(top)
    e = anchor_error(top, positions, quaternions)
    limit = top.spacing if material.linear_limit is None else material.linear_limit
    drive = linear_drive(e, k, hessian)
    lim = soft_limit(e, limit, material.limit_factor * k, hessian)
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
