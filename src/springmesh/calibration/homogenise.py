"""From springs to a continuum: the effective membrane and bending constants of a lattice.

Lattice homogenisation by the Cauchy-Born rule. A uniform strain moves every node affinely,
and the strain energy per unit area is the links' energy summed over one representative
column of nodes (one node per layer, at the mesh's centre), divided by the area that column
stands for. Every lattice springmesh builds is a Bravais lattice in its layer: the grid, and
the beehive, a regular triangular lattice. For those the affine motion is the exact small-strain
answer, with no inner relaxation.

The links' stiffness at rest comes from the force laws in ``springmesh.links``, the laws the
engines solve:
- the axial Spring Joint, a central spring, H = k n nᵀ;
- Unity's Spring Joint, zero inside its tolerance dead band; beyond it, the vector spring
  H = k I, reported as such;
- the Configurable Joint's linear drive, the vector spring H = k I on the anchor error.

Voigt notation throughout: strain (ε_xx, ε_yy, γ_xy) with γ the engineering shear,
stress (N_xx, N_yy, N_xy) in N/m, so C is the membrane stiffness matrix [N/m].

Bending (Kirchhoff: normals stay normal):
- each link's in-plane stiffness acts at its mean height, about the stiffness-weighted
  neutral plane (the parallel-axis rule; layers perfectly coupled, the interlayer links'
  shear compliance neglected: an upper bound for a pad);
- plus, for Configurable Joints, the angular drives k_s |Δθ|² with the node rotations
  following the surface's slope, Δθ = K d for curvature K. The linear drives' share, which
  the node rotations cancel, is left out.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from springmesh import links
from springmesh.errors import ParameterError
from springmesh.material import Material
from springmesh.topology import Topology

# Unit strains in Voigt order: ε_xx, ε_yy, γ_xy (engineering shear: ε_xy = γ/2).
_STRAINS = np.array([[[1, 0], [0, 0]], [[0, 0], [0, 1]], [[0, 0.5], [0.5, 0]]], dtype=float)
# Unit curvatures: κ_xx, κ_yy, 2κ_xy.
_CURVATURES = _STRAINS
_ISO_RTOL = 1e-9


@dataclasses.dataclass(frozen=True)
class Continuum:
    """A lattice's effective continuum constants. Membrane values are per unit width [N/m]:
    E·t, not E. ``membrane`` and ``bending`` are 3x3 Voigt matrices."""

    model: str  # the link law: axial, unity (beyond its dead band) or configurable
    kind: str
    spacing: float  # [m]
    area_per_node: float  # the area one column of nodes stands for [m^2]
    membrane: np.ndarray  # C [N/m]
    bending: np.ndarray  # D [N m]
    areal_density: float  # [kg/m^2]
    notes: tuple[str, ...]
    # Layers: the stack's height (L-1) D [m] and its stiffness under a uniform vertical strain
    # with no lateral strain, per unit area [N/m] (0 for one layer).
    stack_height: float = 0.0
    through_thickness: float = 0.0

    @property
    def youngs_through_thickness(self) -> float:
        """The stack's modulus through its thickness [Pa]: through_thickness / stack_height."""
        return self.through_thickness / self.stack_height if self.stack_height > 0 else 0.0

    @property
    def compliance(self) -> np.ndarray:
        """S = C^-1; a zero-energy mode (no shear stiffness) left as a near-infinite entry."""
        c = self.membrane
        if np.linalg.cond(c) < 1e12:
            return np.linalg.inv(c)
        scale = max(float(np.max(np.abs(np.diag(c)))), 1e-300)
        return np.linalg.inv(c + 1e-13 * scale * np.eye(3))

    def youngs_at(self, angle: float) -> float:
        """E·t for uniaxial stress at ``angle`` [rad] from x [N/m]."""
        cs, sn = math.cos(angle), math.sin(angle)
        a = np.array([cs * cs, sn * sn, cs * sn])
        e = 1.0 / float(a @ self.compliance @ a)
        return e if e > 1e-9 * float(np.max(np.diag(self.membrane))) else 0.0

    @property
    def youngs_x(self) -> float:
        return self.youngs_at(0.0)

    @property
    def youngs_y(self) -> float:
        return self.youngs_at(math.pi / 2)

    @property
    def youngs_diagonal(self) -> float:
        return self.youngs_at(math.pi / 4)

    @property
    def poisson(self) -> float:
        """ν_xy = -ε_yy / ε_xx under uniaxial stress along x."""
        s = self.compliance
        return float(-s[0, 1] / s[0, 0])

    @property
    def shear(self) -> float:
        """G·t [N/m]: 0 where the lattice has no shear stiffness."""
        g = 1.0 / float(self.compliance[2, 2])
        return g if g > 1e-9 * float(np.max(np.diag(self.membrane))) else 0.0

    @property
    def anisotropy(self) -> float:
        """max / min of E·t over directions (1: the same in every direction; inf: a
        direction with no stiffness)."""
        e = [self.youngs_at(a) for a in np.linspace(0.0, math.pi, 181)]
        return float(max(e) / min(e)) if min(e) > 0 else math.inf

    @property
    def isotropic(self) -> bool:
        c = self.membrane
        ref = max(abs(c[0, 0]), 1e-300)
        return bool(
            abs(c[0, 0] - c[1, 1]) <= _ISO_RTOL * ref
            and abs(c[0, 2]) <= _ISO_RTOL * ref
            and abs(c[1, 2]) <= _ISO_RTOL * ref
            and abs(c[2, 2] - (c[0, 0] - c[0, 1]) / 2) <= _ISO_RTOL * ref
        )

    @property
    def bending_x(self) -> float:
        """D_11 [N m]: the moment per width for a unit curvature along x."""
        return float(self.bending[0, 0])

    @property
    def bending_y(self) -> float:
        return float(self.bending[1, 1])

    def to_dict(self, thickness: float | None = None) -> dict[str, Any]:
        """The constants by name (and with ``thickness`` [m], the bulk E, G and density)."""
        out: dict[str, Any] = {
            "model": self.model,
            "topology": self.kind,
            "spacing": self.spacing,
            "membrane_stiffness_x": self.youngs_x,
            "membrane_stiffness_y": self.youngs_y,
            "membrane_stiffness_diagonal": self.youngs_diagonal,
            "poisson": self.poisson,
            "shear_stiffness": self.shear,
            "areal_density": self.areal_density,
            "bending_stiffness_x": self.bending_x,
            "bending_stiffness_y": self.bending_y,
            "anisotropy": self.anisotropy,
            "isotropic": self.isotropic,
            "membrane_matrix": self.membrane.tolist(),
            "bending_matrix": self.bending.tolist(),
        }
        if self.stack_height > 0:
            out["stack_height"] = self.stack_height
            out["youngs_modulus_through_thickness"] = self.youngs_through_thickness
        if thickness is not None:
            out.update(
                thickness=thickness,
                youngs_modulus_x=self.youngs_x / thickness,
                youngs_modulus_y=self.youngs_y / thickness,
                shear_modulus=self.shear / thickness,
                density=self.areal_density / thickness,
            )
        out["notes"] = list(self.notes)
        return out


def _column(top: Topology) -> np.ndarray:
    """The nodes of the column nearest the middle of the top layer: one per layer."""
    top_layer = np.flatnonzero(top.layer == 0)
    deg = top.degree()[top_layer]
    full = top_layer[deg == deg.max()]
    xy = top.positions[:, :2]
    centre = xy[top_layer].mean(axis=0)
    pick = full[np.argmin(np.linalg.norm(xy[full] - centre, axis=1))]
    same = np.all(np.isclose(xy, xy[pick], atol=1e-9 * top.spacing), axis=1)
    col = np.flatnonzero(same)
    # The column must be inside: every node of it with its layer's full complement of links.
    if top.perimeter[col].any():
        raise ParameterError("cells", top.cells, "must be at least 2 per side to homogenise")
    return col


def _area(top: Topology, node: int) -> float:
    """A third of the area of the top-layer triangles around ``node``."""
    tri = top.triangles[(top.triangles == node).any(axis=1)]
    p = top.positions
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    return float(np.linalg.norm(np.cross(b - a, c - a), axis=1).sum() / 6.0)


def _rest_hessians(top: Topology, material: Material, idx: np.ndarray, d0: np.ndarray):
    """(model, H (m, 3, 3)) of the links ``idx`` at rest under the material's law."""
    model = links.model_of(material)
    k = material.link_coefficients(top)[0][idx]
    if model == "axial":
        r = top.rest_length[idx]
        return model, links.range_spring(d0, r, r, k).hess
    # Unity's Spring Joint and the Configurable Joint's linear drive: a vector spring k I
    # (Unity's only beyond its dead band; noted by the caller).
    return model, links.linear_drive(np.zeros_like(d0), k).hess


def homogenise(top: Topology, material: Material) -> Continuum:
    """The effective membrane and bending constants of ``top`` built of ``material``."""
    col = _column(top)
    a_node = _area(top, col[0])
    ends = np.isin(top.links, col)
    idx = np.flatnonzero(ends.any(axis=1))
    weight = 0.5 * ends[idx].sum(axis=1)  # a link shared with a neighbour counts half
    pos = top.positions
    d0 = pos[top.links[idx, 1]] - pos[top.links[idx, 0]]
    z = 0.5 * (pos[top.links[idx, 0], 2] + pos[top.links[idx, 1], 2])
    model, hess = _rest_hessians(top, material, idx, d0)

    # Each link's membrane matrix: C_ab = (E_a d)ᵀ H (E_b d), in-plane strains only.
    strained = np.einsum("aij,mj->mai", _STRAINS, d0[:, :2])  # (m, 3, 2)
    per_link = np.einsum("mai,mij,mbj->mab", strained, hess[:, :2, :2], strained)
    per_link *= weight[:, None, None] / a_node
    membrane = per_link.sum(axis=0)

    vertical = np.zeros_like(d0)
    vertical[:, 2] = d0[:, 2]  # a unit ε_zz moves each link's end by its height
    through = float(np.einsum("mi,mij,mj,m->", vertical, hess, vertical, weight) / a_node)

    c11 = per_link[:, 0, 0] + per_link[:, 1, 1]
    z_bar = float((c11 * z).sum() / c11.sum()) if c11.sum() > 0 else 0.0
    bending = (per_link * ((z - z_bar) ** 2)[:, None, None]).sum(axis=0)
    notes = []
    if model == "configurable":
        ks, _ = material.angular_coefficients(top)
        turned = np.einsum("aij,mj->mai", _CURVATURES, d0[:, :2])
        bending = bending + ks * np.einsum(
            "mai,mbi->ab", turned * weight[:, None, None], turned
        ) / a_node  # fmt: skip
        notes.append(
            "Configurable Joint: the linear drive is a vector spring, so the in-plane Poisson "
            "ratio is 0 whatever the lattice; bending from the angular drives k_s = "
            f"{ks:.4g} N m/rad"
        )
    if model == "unity":
        notes.append(
            "Unity Spring Joint: no stiffness at all for link displacements inside its dead "
            f"band ({links.spring_range(material)[1]:.4g} m, a strain of "
            f"{links.spring_range(material)[1] / top.spacing:.3g}); the constants are those "
            "beyond it, where each link is a vector spring"
        )
    if top.n_layers == 1 and model != "configurable":
        notes.append(
            "a single layer of Spring Joints has no bending stiffness: it folds like wet paper "
            "(Configurable Joints or layers give it one)"
        )
    if top.kind == "grid" and top.params.get("connectivity") == 4 and model == "axial":
        notes.append("4-connectivity with central springs has no shear stiffness: it shears "
                     "freely (a mechanism)")  # fmt: skip
    if top.n_layers > 1:
        notes.append(
            "layers: bending by the parallel-axis rule about the neutral plane (layers "
            "perfectly coupled): an upper bound; the interlayer shear softens it"
        )
    nodes = len(col)
    density = material.node_mass * nodes / a_node
    height = (top.n_layers - 1) * top.layer_separation
    return Continuum(
        model, top.kind, top.spacing, a_node, membrane, bending, density, tuple(notes),
        height, through,
    )  # fmt: skip
