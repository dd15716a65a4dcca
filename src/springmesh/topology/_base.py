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

from springmesh.errors import ParameterError, check_int, check_positive


class LinkKind(IntEnum):
    """What a link is, in the paper's vocabulary."""

    STRAIGHT = 0  # in-layer link along a lattice axis (grid N/E/S/W, every beehive link)
    DIAGONAL = 1  # in-layer grid diagonal, length sqrt(2)*S
    VERTICAL = 2  # inter-layer 1:1 link, length D
    INTERLAYER_DIAGONAL = 3  # inter-layer link to a neighbour of the node in the next layer


LINK_KIND_NAMES: tuple[str, ...] = tuple(k.name.lower() for k in LinkKind)


KINDS = ("grid", "beehive", "multilayer")
_DTYPES: dict[str, Any] = {
    "positions": np.float64, "layer": np.int32, "grid_index": np.int32, "perimeter": np.bool_,
    "links": np.int32, "link_kind": np.uint8, "rest_length": np.float64,
    "stiffness_factor": np.float64, "link_layer": np.int32, "triangles": np.int32,
    "triangle_layer": np.int32,
}  # fmt: skip


def _checked_array(name: str, a: Any, dtype: Any) -> np.ndarray:
    """``a`` as a frozen array of ``dtype``, refusing what would change meaning on the way:
    complex numbers, text, fractional or out-of-range integers, non-boolean flags."""
    try:
        arr = np.asarray(a)
    except (TypeError, ValueError):
        raise ParameterError(name, type(a).__name__, "must be an array of numbers") from None
    kind = arr.dtype.kind
    want = np.dtype(dtype)
    if want.kind == "b":
        ok = kind == "b" or (kind in "iu" and arr.size and set(np.unique(arr)) <= {0, 1})
        ok = ok or arr.size == 0
    elif want.kind in "iu":
        ok = kind in "iub" or arr.size == 0
        if kind == "f" and arr.size and np.isfinite(arr).all() and (arr == np.round(arr)).all():
            ok = True  # whole numbers written as floats (JSON)
        if ok and arr.size and kind != "b":
            info = np.iinfo(want)
            ok = arr.min() >= info.min and arr.max() <= info.max
    else:
        ok = kind in "fiu" or arr.size == 0
    if not ok:
        raise ParameterError(name, f"array of {arr.dtype}", f"must hold {want} values")
    return _frozen(arr, dtype)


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
        # Validated here, once, for every way a topology is made (builders and files): what a
        # file may hold is anything, so types, shapes, ranges and indices are all checked.
        set_ = object.__setattr__
        if self.kind not in KINDS:
            raise ParameterError("kind", self.kind, "must be one of " + ", ".join(KINDS))
        for name, dtype in _DTYPES.items():
            set_(self, name, _checked_array(name, getattr(self, name), dtype))
        if len(self.cells) != 2:
            raise ParameterError("cells", self.cells, "must be two integers >= 1")
        set_(self, "cells", tuple(check_int("cells", c, 1) for c in self.cells))
        set_(self, "spacing", check_positive("spacing", self.spacing))
        set_(self, "n_layers", check_int("n_layers", self.n_layers, 1))
        set_(self, "layer_separation", check_positive(
            "layer_separation", self.layer_separation, allow_zero=True))  # fmt: skip
        if not isinstance(self.params, dict):
            raise ParameterError("params", self.params, "must be a mapping")
        set_(self, "params", dict(self.params))
        n = len(self.positions)
        shapes = {
            "positions": (n, 3), "layer": (n,), "grid_index": (n, 2), "perimeter": (n,),
            "links": (len(self.links), 2), "triangles": (len(self.triangles), 3),
        }  # fmt: skip
        m = len(self.links)
        for name in ("link_kind", "rest_length", "stiffness_factor", "link_layer"):
            shapes[name] = (m,)
        shapes["triangle_layer"] = (len(self.triangles),)
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                got = getattr(self, name).shape
                raise ParameterError(name, f"array of shape {got}", f"must have shape {shape}")
        for name in ("positions", "rest_length", "stiffness_factor"):
            if not np.isfinite(getattr(self, name)).all():
                raise ParameterError(name, "array with NaN/inf", "must be finite")
        if m and not (self.rest_length > 0).all():
            raise ParameterError("rest_length", "a length <= 0", "must be > 0")
        if m and not (self.stiffness_factor > 0).all():
            raise ParameterError("stiffness_factor", "a factor <= 0", "must be > 0")
        for name, top in (("links", n), ("triangles", n)):
            a = getattr(self, name)
            if a.size and (a.min() < 0 or a.max() >= top):
                raise ParameterError(
                    name, "an index out of range", f"must be node indices 0..{n - 1}"
                )
        if m and (self.links[:, 0] == self.links[:, 1]).any():
            raise ParameterError("links", "a link from a node to itself", "must join two nodes")
        if m and self.link_kind.max() >= len(LinkKind):
            raise ParameterError(
                "link_kind", int(self.link_kind.max()), f"must be one of {LINK_KIND_NAMES}"
            )
        for name in ("layer", "link_layer", "triangle_layer"):
            a = getattr(self, name)
            if a.size and (a.min() < 0 or a.max() >= self.n_layers):
                raise ParameterError(
                    name, "a layer out of range", f"must be in 0..{self.n_layers - 1}"
                )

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
