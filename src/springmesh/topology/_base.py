"""The Topology: plain, immutable numpy arrays describing an MSD mesh.

A topology knows nothing of engines or materials: nodes (positions, layer, index-space
coordinates, perimeter flag), links (node pairs, kind, rest length, stiffness factor) and the
render surface (triangles per layer). z is up, units are metres.
"""

from __future__ import annotations

import dataclasses
from enum import IntEnum
from typing import Any

import numpy as np

from springmesh.errors import ParameterError


class LinkKind(IntEnum):
    """What a link is, in the paper's vocabulary."""

    STRAIGHT = 0  # in-layer link along a lattice axis (grid N/E/S/W, every beehive link)
    DIAGONAL = 1  # in-layer grid diagonal, length sqrt(2)*S
    VERTICAL = 2  # inter-layer 1:1 link, length D
    INTERLAYER_DIAGONAL = 3  # inter-layer link to a neighbour of the node in the next layer


LINK_KIND_NAMES: tuple[str, ...] = tuple(k.name.lower() for k in LinkKind)


def _frozen(a: np.ndarray, dtype: Any) -> np.ndarray:
    out = np.ascontiguousarray(a, dtype=dtype)
    if out is a:
        out = out.copy()
    out.flags.writeable = False
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class Topology:
    """An MSD mesh: nodes, links and render triangles, all read-only arrays.

    Node arrays have length N, link arrays length M, triangle arrays length T.
    """

    kind: str  # "grid", "beehive" or "multilayer"
    positions: np.ndarray  # (N, 3) float64, rest positions [m]
    layer: np.ndarray  # (N,) int32, 0 is the top layer, layers stack downward
    grid_index: np.ndarray  # (N, 2) int32, (ix, iy) in the layer's index space
    perimeter: np.ndarray  # (N,) bool, on the perimeter of its own layer
    links: np.ndarray  # (M, 2) int32, node pairs, each pair once
    link_kind: np.ndarray  # (M,) uint8, a LinkKind
    rest_length: np.ndarray  # (M,) float64 [m]
    stiffness_factor: np.ndarray  # (M,) float64, multiplies the material's k and c
    link_layer: np.ndarray  # (M,) int32, layer of the link (the deeper one if inter-layer)
    triangles: np.ndarray  # (T, 3) int32, counter-clockwise seen from +z
    triangle_layer: np.ndarray  # (T,) int32
    spacing: float  # S [m]
    cells: tuple[int, int]  # cells per side of the index space
    n_layers: int = 1
    layer_separation: float = 0.0  # D [m]
    params: dict[str, Any] = dataclasses.field(default_factory=dict)  # how it was built

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "positions", _frozen(self.positions, np.float64))
        set_(self, "layer", _frozen(self.layer, np.int32))
        set_(self, "grid_index", _frozen(self.grid_index, np.int32))
        set_(self, "perimeter", _frozen(self.perimeter, np.bool_))
        set_(self, "links", _frozen(self.links, np.int32))
        set_(self, "link_kind", _frozen(self.link_kind, np.uint8))
        set_(self, "rest_length", _frozen(self.rest_length, np.float64))
        set_(self, "stiffness_factor", _frozen(self.stiffness_factor, np.float64))
        set_(self, "link_layer", _frozen(self.link_layer, np.int32))
        set_(self, "triangles", _frozen(self.triangles, np.int32))
        set_(self, "triangle_layer", _frozen(self.triangle_layer, np.int32))
        set_(self, "cells", (int(self.cells[0]), int(self.cells[1])))
        set_(self, "params", dict(self.params))
        n = len(self.positions)
        if self.positions.shape != (n, 3):
            raise ValueError(f"positions must be (N, 3), got {self.positions.shape}")
        for name in ("layer", "perimeter", "grid_index"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} must have one row per node ({n})")
        m = len(self.links)
        for name in ("link_kind", "rest_length", "stiffness_factor", "link_layer"):
            if len(getattr(self, name)) != m:
                raise ValueError(f"{name} must have one entry per link ({m})")

    # -- sizes -------------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return len(self.positions)

    @property
    def n_links(self) -> int:
        return len(self.links)

    # -- node sets ---------------------------------------------------------------------
    def layer_nodes(self, layer: int) -> np.ndarray:
        """Indices of the nodes of one layer (0 = top)."""
        if not 0 <= layer < self.n_layers:
            raise ParameterError("layer", layer, f"must be in 0..{self.n_layers - 1}")
        return np.flatnonzero(self.layer == layer)

    def perimeter_nodes(self, layer: int | None = None) -> np.ndarray:
        """Perimeter node indices of one layer, or of every layer (the body's sides)."""
        mask = self.perimeter if layer is None else self.perimeter & (self.layer == layer)
        if layer is not None and not 0 <= layer < self.n_layers:
            raise ParameterError("layer", layer, f"must be in 0..{self.n_layers - 1}")
        return np.flatnonzero(mask)

    def surface_nodes(self) -> np.ndarray:
        """Nodes on the body's outer surface: every layer's perimeter, plus top and bottom."""
        mask = self.perimeter | (self.layer == 0) | (self.layer == self.n_layers - 1)
        return np.flatnonzero(mask)

    def degree(self) -> np.ndarray:
        """Links per node (connectivity), (N,) int."""
        return np.bincount(self.links.ravel(), minlength=self.n_nodes)

    # -- derived -----------------------------------------------------------------------
    def with_positions(self, positions: np.ndarray) -> Topology:
        """The same connectivity with other rest positions (a template); rest lengths follow."""
        p = np.asarray(positions, dtype=np.float64)
        if p.shape != self.positions.shape:
            raise ParameterError(
                "positions", f"array of shape {p.shape}", f"must have shape {self.positions.shape}"
            )
        if not np.isfinite(p).all():
            raise ParameterError("positions", "array with NaN/inf", "must be finite")
        rest = np.linalg.norm(p[self.links[:, 1]] - p[self.links[:, 0]], axis=1)
        if self.n_links and rest.min() <= 0:
            raise ParameterError("positions", "coincident linked nodes", "links need length > 0")
        return dataclasses.replace(self, positions=p, rest_length=rest)

    def equals(self, other: Topology) -> bool:
        """Exact equality of every array and scalar."""
        if not isinstance(other, Topology):
            return False
        for f in dataclasses.fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray):
                if a.dtype != b.dtype or a.shape != b.shape or not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    def __repr__(self) -> str:
        return (
            f"Topology(kind={self.kind!r}, cells={self.cells}, layers={self.n_layers}, "
            f"nodes={self.n_nodes}, links={self.n_links}, spacing={self.spacing})"
        )


ARRAY_FIELDS: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(Topology) if f.type == "np.ndarray"
)
