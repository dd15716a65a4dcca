"""The link models: how a mesh's joints combine the laws, one object per model.

A link model is resolved once from a topology and a material (:func:`model`): every
coefficient its links need (k, c per link; the range and its tolerance; the Configurable
Joint's limit, its limit factor and angular drive), and what follows from them (a node's
inertia, the stiffest link). It then gives, at node positions and orientations, each link's

- ``terms``: energy, gradient and a positive semi-definite Hessian block with respect to the
  link's own degrees of freedom (its two ends' translations, and where nodes rotate their
  rotations: see :class:`LinkTerms`);
- ``dampers``: the dampers' generalised force at node velocities and its (PSD) Jacobian;
- ``static_force``, ``strain``, ``torn``: what the measurements and the tearing rule read.

The oracle, the measurements and the engines' builders take what they need from the
object; the laws themselves are ``links.laws``. Adding a link model is a subclass with
``of``, ``terms``, ``dampers``, ``variable`` and a ``register`` line (docs/architecture.md).

The models (see ../shared/reference/unity-original.md):

- **axial** Spring Joint: E = 1/2 k (|d| - r)^2 on the link vector d = x_b - x_a.
- **unity** Spring Joint: Unity's Spring Joint is PhysX's distance joint with its anchors
  coincident at the start. With the nodes' rotation frozen the spring acts on u = d - d0 and
  only outside [lo, hi] = [min_distance - tolerance, max_distance + tolerance]. Both are a
  range spring on w = d - offset (axial: offset 0, the range [r, r]). The damper acts along w
  while the spring acts.
- **configurable** (PhysX's D6 joint, anchors coincident at the start): on the anchor error
  e = R_b^T (x_a - x_b) - d0 (the child a in the parent b's frame, minus where it started) a
  linear drive 1/2 k |e|^2 and a soft limit 1/2 k_l sum_i (|e_i| - L)_+^2 per axis; on the
  relative rotation theta = log(R_a R_b^T) an angular drive 1/2 k_s |theta|^2 (Unity's "X and
  YZ" drive with equal twist and swing stiffness). Dampers c on every axis of e's rate, c_l
  on the axes beyond the limit, and c_s on the relative angular velocity.

Rotations are perturbed on the left, in the world frame: R <- exp(delta) R. The gradient with
respect to delta is then the negative of the torque on the node.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np
from scipy.spatial.transform import Rotation

from springmesh.errors import ParameterError, check_choice
from springmesh.links import laws
from springmesh.material import Material
from springmesh.topology import Topology

_EYE = np.eye(3)


@dataclasses.dataclass(frozen=True)
class LinkTerms:
    """Per link: energy (M,), gradient (M, E, 3) and PSD Hessian (M, 3E, 3E) (None when not
    asked for) with respect to its ends' degrees of freedom, in the order of ``ENDS``: x_a,
    x_b (translations), then, where nodes rotate, r_a, r_b (world rotation increments). For
    ``dampers`` the energy is the power they dissipate, the gradient their generalised force
    (the node's force is its negative) and the Hessian its Jacobian with respect to the same
    ends' velocities."""

    energy: np.ndarray
    grad: np.ndarray
    hess: np.ndarray | None


ENDS = ("x_a", "x_b", "r_a", "r_b")


def link_vectors(links: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(M, 3) vector from each link's first node to its second."""
    p = np.asarray(positions)
    return p[links[:, 1]] - p[links[:, 0]]


def joint_frames(
    links: np.ndarray, d0: np.ndarray, positions: np.ndarray, quaternions: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A Configurable Joint's frames: v = x_a - x_b (M, 3), R_b (M, 3, 3), the anchor error
    e = R_b^T v - (x_a - x_b at the start) and theta = log(R_a R_b^T) (world), from the
    start's link vectors d0 = x_b - x_a. ``quaternions`` None: every node unrotated."""
    a, b = links[:, 0], links[:, 1]
    p = np.asarray(positions, dtype=float)
    v = p[a] - p[b]
    if quaternions is None:
        return v, np.broadcast_to(_EYE, (len(a), 3, 3)), v + d0, np.zeros((len(a), 3))
    rot = Rotation.from_quat(np.asarray(quaternions, dtype=float), scalar_first=True)
    r_b = rot[b].as_matrix()
    e = np.einsum("mji,mj->mi", r_b, v) + d0
    theta = (rot[a] * rot[b].inv()).as_rotvec()
    return v, r_b, e, theta


def _cross_matrix(v: np.ndarray) -> np.ndarray:
    """(M, 3, 3) [v]x, so that [v]x w = v x w."""
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2] = -v[:, 2], v[:, 1]
    out[:, 1, 0], out[:, 1, 2] = v[:, 2], -v[:, 0]
    out[:, 2, 0], out[:, 2, 1] = -v[:, 1], v[:, 0]
    return out


def _pair(h: np.ndarray) -> np.ndarray:
    """(M, 6, 6) [[H, -H], [-H, H]]: a block H on the difference of two ends."""
    return np.block([[h, -h], [-h, h]])


@dataclasses.dataclass(frozen=True, eq=False)
class LinkModel:
    """What every link model resolves from the material (see the module docstring)."""

    name: ClassVar[str] = ""
    links: np.ndarray  # (M, 2) child a, parent b
    rest: np.ndarray  # (M,) rest length [m]
    d0: np.ndarray  # (M, 3) the link vector x_b - x_a at the start
    k: np.ndarray  # (M,) [N/m]
    c: np.ndarray  # (M,) [N s/m]
    node_inertia: float  # a node's moment of inertia (its sphere's) [kg m^2]
    strain_stiffening: float
    strain_damping: float
    break_strain: float | None
    break_force: float | None

    @property
    def rotates(self) -> bool:
        """Whether the nodes' rotations are degrees of freedom of this model's links."""
        return False

    @property
    def n_links(self) -> int:
        return len(self.links)

    @classmethod
    def of(cls, top: Topology, material: Material) -> LinkModel:
        raise NotImplementedError

    @staticmethod
    def common(top: Topology, material: Material) -> dict:
        """The fields every model resolves the same way."""
        k, c = material.link_coefficients(top)
        r = material.radius(top)
        return dict(
            links=top.links, rest=np.ascontiguousarray(top.rest_length, dtype=float),
            d0=link_vectors(top.links, top.positions), k=k, c=c,
            node_inertia=sphere_inertia(material.node_mass, r),
            strain_stiffening=material.strain_stiffening, strain_damping=material.strain_damping,
            break_strain=material.break_strain, break_force=material.break_force,
        )  # fmt: skip

    # -- what each model writes -------------------------------------------------------
    def terms(
        self,
        positions: np.ndarray,
        quaternions: np.ndarray | None = None,
        hessian: bool | str = True,
    ) -> LinkTerms:
        """Energy, gradient and Hessian blocks at these nodes. ``hessian``: True, PSD blocks
        (for an implicit solver's Newton matrix); "exact", the energy's own second
        derivative (pulled back by R <- exp(delta) R), which may be indefinite; False, none."""
        raise NotImplementedError

    def dampers(
        self,
        positions: np.ndarray,
        quaternions: np.ndarray | None,
        velocities: np.ndarray,
        angular_velocities: np.ndarray | None = None,
    ) -> LinkTerms:
        raise NotImplementedError

    def variable(self, positions: np.ndarray, quaternions: np.ndarray | None = None):
        """(M, 3) the vector the link's law acts on, and whether its strain is a stretch
        (|w| - r) / r (True) or a separation |w| / r (False)."""
        raise NotImplementedError

    # -- what follows from them ---------------------------------------------------------
    def static_force(
        self, positions: np.ndarray, quaternions: np.ndarray | None = None
    ) -> np.ndarray:
        """(M,) magnitude of each link's static (spring, not damper) force on its child [N]."""
        return np.linalg.norm(self.terms(positions, quaternions, False).grad[:, 0], axis=1)

    def strain(self, positions: np.ndarray, quaternions: np.ndarray | None = None) -> np.ndarray:
        """(M,) strain of each link (``laws.strain_1`` on the law's variable)."""
        w, stretch = self.variable(positions, quaternions)
        out = np.empty(self.n_links)
        laws.strains(np.ascontiguousarray(w, dtype=float), self.rest, stretch, out)
        return out

    def torn(self, positions: np.ndarray, quaternions: np.ndarray | None = None) -> np.ndarray:
        """(M,) bool: the links whose strain passes ``break_strain`` or whose static force
        passes ``break_force`` (none if the material does not tear)."""
        out = np.zeros(self.n_links, bool)
        if self.break_strain is not None:
            out |= self.strain(positions, quaternions) > self.break_strain
        if self.break_force is not None:
            out |= self.static_force(positions, quaternions) > self.break_force
        return out

    def stiffest(self) -> float:
        """The stiffest link's k [N/m] (0 for a mesh without links)."""
        return float(self.k.max(initial=0.0))


@dataclasses.dataclass(frozen=True, eq=False)
class RangeSpring(LinkModel):
    """A Spring Joint: a range spring on w = x_b - x_a - offset, acting outside [lo, hi], and
    its damper along w while it acts. Translations only."""

    offset: np.ndarray  # (M, 3)
    lo: np.ndarray  # (M,)
    hi: np.ndarray  # (M,)

    def variable(self, positions, quaternions=None):
        return link_vectors(self.links, positions) - self.offset, self.name == "axial"

    def terms(self, positions, quaternions=None, hessian=True):
        # ("exact" too takes the law's blocks: a compressed spring's transverse curvature,
        # negative, is clamped at 0; the oracle's Spring Joint meshes converge with it.)
        w, _ = self.variable(positions)
        t = laws.range_spring(w, self.lo, self.hi, self.k, bool(hessian))
        grad = np.stack([-t.grad, t.grad], axis=1)  # dw/dx_a = -I, dw/dx_b = I
        return LinkTerms(t.energy, grad, _pair(t.hess) if hessian else None)

    def dampers(self, positions, quaternions, velocities, angular_velocities=None):
        w, _ = self.variable(positions)
        length = np.linalg.norm(w, axis=1)
        acts = laws.spring_acts_1(length, self.lo, self.hi)
        rate = link_vectors(self.links, velocities)
        f, jac = laws.axial_damper(w, rate, self.c, acts)
        power = np.einsum("mi,mi->m", f, rate)  # c (rate . n)^2: the dissipation rate
        return LinkTerms(power, np.stack([-f, f], axis=1), _pair(jac))


@dataclasses.dataclass(frozen=True, eq=False)
class AxialSpring(RangeSpring):
    name: ClassVar[str] = "axial"

    @classmethod
    def of(cls, top, material):
        base = cls.common(top, material)
        r = base["rest"]
        return cls(**base, offset=np.zeros((len(r), 3)), lo=r, hi=r)


@dataclasses.dataclass(frozen=True, eq=False)
class UnitySpring(RangeSpring):
    name: ClassVar[str] = "unity"

    @classmethod
    def of(cls, top, material):
        base = cls.common(top, material)
        lo, hi = spring_range(material)
        m = len(base["rest"])
        return cls(**base, offset=base["d0"], lo=np.full(m, lo), hi=np.full(m, hi))


@dataclasses.dataclass(frozen=True, eq=False)
class ConfigurableJoint(LinkModel):
    """Unity's Configurable Joint (see the module docstring)."""

    name: ClassVar[str] = "configurable"
    limit: float  # the soft linear limit L [m]
    kl: np.ndarray  # (M,) its spring beyond L
    cl: np.ndarray  # (M,) its damper beyond L
    ks: float  # the angular drive [N m/rad]
    cs: float  # its damper [N m s/rad]
    turning: bool  # the nodes rotate (not the material's freeze_rotation)

    @property
    def rotates(self) -> bool:
        return self.turning

    @classmethod
    def of(cls, top, material):
        base = cls.common(top, material)
        kl, cl = cj_limit_coefficients(material, base["k"], base["c"])
        ks, cs = material.angular_coefficients(top)
        return cls(
            **base, limit=cj_limit(material, top), kl=kl, cl=cl, ks=ks, cs=cs,
            turning=not material.freeze_rotation,
        )  # fmt: skip

    def _frames(self, positions, quaternions):
        return joint_frames(self.links, self.d0, positions, quaternions if self.turning else None)

    def variable(self, positions, quaternions=None):
        return self._frames(positions, quaternions)[2], False

    def _jacobian(self, v, r_b):
        """(M, 3, 3E) de/d(ends) = R_b^T [I, -I, 0, [v]x] (rotating) or [I, -I]."""
        rt = np.transpose(r_b, (0, 2, 1))
        cols = [rt, -rt]
        if self.turning:
            cols += [np.zeros_like(rt), rt @ _cross_matrix(v)]
        return np.concatenate(cols, axis=2)

    def terms(self, positions, quaternions=None, hessian=True):
        v, r_b, e, theta = self._frames(positions, quaternions)
        drive = laws.linear_drive(e, self.k, bool(hessian))
        lim = laws.soft_limit(e, self.limit, self.kl, bool(hessian))
        ge = drive.grad + lim.grad  # dE/de
        jac = self._jacobian(v, r_b)
        grad = np.einsum("mij,mi->mj", jac, ge).reshape(len(e), -1, 3)
        energy = drive.energy + lim.energy
        hess = None
        if hessian:
            hess = np.einsum("mki,mkl,mlj->mij", jac, drive.hess + lim.hess, jac)
            if self.turning:
                # e's own curvature in the parent's turn, at the drives' force g = R_b dE/de:
                # d2/dr_b2 sym(g v^T) - (g . v) I, d2/dr_b dx_a = [g]x (and -[g]x for x_b).
                # (Gauss-Newton alone, with the angular Jacobians taken as I, converged only
                # linearly: docs/oracle.md.)
                g = np.einsum("mij,mj->mi", r_b, ge)
                gx = _cross_matrix(g)
                gv = g[:, :, None] * v[:, None, :]
                hess[:, 9:, 9:] += (
                    0.5 * (gv + np.transpose(gv, (0, 2, 1)))
                    - np.einsum("mi,mi->m", g, v)[:, None, None] * _EYE
                )
                hess[:, 9:, 0:3] += gx
                hess[:, 9:, 3:6] -= gx
                hess[:, 0:3, 9:] -= gx
                hess[:, 3:6, 9:] += gx
        if self.turning:
            # d theta / d r_a = J_l^-1(theta), d theta / d r_b = -J_r^-1(theta); both map theta
            # to itself, so the gradient is exactly k_s theta on a and -k_s theta on b, and
            # the Hessian (of the energy pulled back by R <- exp(delta) R) is the symmetric
            # part of those Jacobians: k_s [[S, -J_r^-1], [-J_l^-1, S]], S = I + c [theta]x^2.
            energy = energy + 0.5 * self.ks * np.einsum("mi,mi->m", theta, theta)
            grad[:, 2] += self.ks * theta
            grad[:, 3] -= self.ks * theta
            if hessian:
                tx = _cross_matrix(theta)
                tx2 = tx @ tx
                angle = np.linalg.norm(theta, axis=1)
                small = angle < 1e-4
                safe = np.where(small, 1.0, angle)
                c = np.where(
                    small, 1.0 / 12.0,
                    1.0 / safe**2 - (1.0 + np.cos(safe)) / (2.0 * safe * np.sin(safe)),
                )[:, None, None]  # fmt: skip
                sym = _EYE + c * tx2
                jr_inv = sym + 0.5 * tx
                hess[:, 6:9, 6:9] += self.ks * sym
                hess[:, 9:12, 9:12] += self.ks * sym
                hess[:, 6:9, 9:12] -= self.ks * jr_inv
                hess[:, 9:12, 6:9] -= self.ks * np.transpose(jr_inv, (0, 2, 1))
                if hessian != "exact":  # each link's block made PSD (negative eigenvalues dropped)
                    lam, vec = np.linalg.eigh(hess)
                    hess = np.einsum("mik,mk,mjk->mij", vec, np.maximum(lam, 0.0), vec)
        return LinkTerms(energy, grad, hess)

    def dampers(self, positions, quaternions, velocities, angular_velocities=None):
        v, r_b, e, _ = self._frames(positions, quaternions)
        m = len(e)
        jac = self._jacobian(v, r_b)
        a, b = self.links[:, 0], self.links[:, 1]
        u = [np.asarray(velocities)[a], np.asarray(velocities)[b]]
        if self.turning:
            w = np.zeros((len(velocities), 3)) if angular_velocities is None else angular_velocities
            u += [np.asarray(w)[a], np.asarray(w)[b]]
        u = np.concatenate(u, axis=1)  # (M, 3E) the ends' velocities
        q = np.einsum("mij,mj->mi", jac, u)  # de/dt, in the parent's frame
        over = laws.soft_limit_acts(e, self.limit)  # its damper acts where it acts
        coef = self.c[:, None] + self.cl[:, None] * over  # (M, 3) per axis
        f = np.einsum("mij,mi->mj", jac, coef * q)
        jacobian = np.einsum("mki,mk,mkj->mij", jac, coef, jac)
        power = np.einsum("mi,mi->m", coef * q, q)
        if self.turning:
            rel = u[:, 6:9] - u[:, 9:12]
            f[:, 6:9] += self.cs * rel
            f[:, 9:12] -= self.cs * rel
            jacobian[:, 6:, 6:] += self.cs * _pair(np.broadcast_to(_EYE, (m, 3, 3)))
            power = power + self.cs * np.einsum("mi,mi->m", rel, rel)
        return LinkTerms(power, f.reshape(m, -1, 3), jacobian)


# -- the registry --------------------------------------------------------------------------
MODELS: dict[str, type[LinkModel]] = {}


def register(cls: type[LinkModel]) -> type[LinkModel]:
    """Make a link model available by its name (a class decorator)."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} has no name")
    MODELS[cls.name] = cls
    return cls


for _cls in (AxialSpring, UnitySpring, ConfigurableJoint):
    register(_cls)


def model_of(material: Material) -> str:
    """The link model a material's joints realise: "axial", "unity" or "configurable"."""
    return "configurable" if material.joint == "configurable" else material.spring_model


def model(top: Topology, material: Material, name: str | None = None) -> LinkModel:
    """The link model of ``top`` under ``material``, resolved once; ``name`` overrides the
    material's (a registered model's name)."""
    name = name or model_of(material)
    check_choice("link model", name, tuple(MODELS))
    return MODELS[name].of(top, material)


_model = model  # for the functions below, whose ``model`` argument is a name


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


def spring_range(material: Material) -> tuple[float, float]:
    """[lo, hi] of Unity's Spring Joint: its distance range widened by the tolerance."""
    lo = max(0.0, material.min_distance - material.tolerance) if material.min_distance else 0.0
    return lo, material.max_distance + material.tolerance


# -- the mesh-level functions the measurements and older callers use ------------------------
def anchor_error(
    top: Topology, positions: np.ndarray, quaternions: np.ndarray | None = None
) -> np.ndarray:
    """(M, 3) Configurable Joint anchor error e of every link, in the parent's (node b's)
    frame: where the child's (a's) centre is now minus where it started. ``quaternions``
    (N, 4) (w, x, y, z) of the nodes; None: every node unrotated."""
    d0 = link_vectors(top.links, top.positions)
    return joint_frames(top.links, d0, positions, quaternions)[2]


def spring_terms(
    top: Topology,
    material: Material,
    positions: np.ndarray,
    model_name: str | None = None,
    hessian: bool = True,
) -> laws.Terms:
    """The Spring Joint of every link at node ``positions``, with respect to the law's
    variable w (the force on node b is -grad, on a +grad); ``model_name`` overrides the
    material's spring model ("axial" or "unity")."""
    m = model(top, material, model_name or material.spring_model)
    if not isinstance(m, RangeSpring):
        raise ParameterError("model", m.name, "is not a Spring Joint model")
    w, _ = m.variable(positions)
    return laws.range_spring(w, m.lo, m.hi, m.k, hessian)


def static_force(
    top: Topology,
    material: Material,
    positions: np.ndarray,
    quaternions: np.ndarray | None = None,
    model: str | None = None,
) -> np.ndarray:
    """(M,) magnitude of each link's static (spring, not damper) force [N] at ``positions``."""
    return _model(top, material, model).static_force(positions, quaternions)


def link_strain(
    top: Topology,
    material: Material,
    positions: np.ndarray,
    quaternions: np.ndarray | None = None,
) -> np.ndarray:
    """(M,) strain of each link (``laws.strain_1``): axial (|d| - r) / r; unity |d - d0| / r
    (the anchors' separation); configurable |e| / r (the anchor error)."""
    return _model(top, material).strain(positions, quaternions)


def torn(
    top: Topology,
    material: Material,
    positions: np.ndarray,
    quaternions: np.ndarray | None = None,
) -> np.ndarray:
    """(M,) bool: the links whose strain passes ``break_strain`` or whose static force passes
    ``break_force`` at ``positions`` (none if the material does not tear)."""
    return _model(top, material).torn(positions, quaternions)
