"""Resource statistics of a topology, and the paper's Table 1 with honest comparisons."""

from __future__ import annotations

from typing import Any

import numpy as np

from springmesh.topology._base import LINK_KIND_NAMES, Topology
from springmesh.topology.lattice import beehive, grid


def surface_area(top: Topology, layer: int = 0) -> float:
    """Area covered by one layer's render triangles [m^2]."""
    tri = top.triangles[top.triangle_layer == layer]
    p = top.positions[tri]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    return float(0.5 * np.linalg.norm(cross, axis=1).sum())


def resource_stats(top: Topology, colliders: str = "all") -> dict[str, Any]:
    """What the engine must manage: bodies, joints, colliders and connectivity per node.

    colliders: "all" (every node carries a sphere collider) or "top" (top layer only).
    """
    deg = top.degree()
    counts = np.bincount(top.link_kind, minlength=len(LINK_KIND_NAMES))
    n_colliders = top.n_nodes if colliders == "all" else int((top.layer == 0).sum())
    return {
        "kind": top.kind,
        "cells": list(top.cells),
        "layers": top.n_layers,
        "spacing": top.spacing,
        "nodes": top.n_nodes,
        "rigid_bodies": top.n_nodes,
        "links": top.n_links,
        "joints": top.n_links,
        "colliders": n_colliders,
        "links_by_kind": {
            name: int(c) for name, c in zip(LINK_KIND_NAMES, counts, strict=True) if c
        },
        "max_connectivity": int(deg.max(initial=0)),
        "mean_connectivity": float(deg.mean()) if len(deg) else 0.0,
        "perimeter_nodes": int(top.perimeter.sum()),
        "area": surface_area(top),
        "triangles": int(len(top.triangles)),
    }


def _row(label: str, top: Topology) -> dict[str, Any]:
    s = resource_stats(top)
    return {
        "label": label,
        "nodes": s["nodes"],
        "links": s["links"],
        "max_connectivity": s["max_connectivity"],
        "area": s["area"],
    }


def table1(cells: tuple[int, int] = (6, 7), spacing: float = 1.0) -> list[dict[str, Any]]:
    """The paper's Table 1 (grid vs beehive on the same index space) and two fair comparisons.

    The paper's beehive covers only cos30*sin30 of the grid's area, so we also compare a
    beehive filling the grid's area, and a grid with (about) the beehive's node count.
    """
    g = grid(cells, spacing=spacing)
    b_paper = beehive(cells, spacing=spacing, layout="paper")
    b_area = beehive(cells, spacing=spacing, layout="area")
    # Grid with the node count closest to the paper beehive's, keeping the aspect ratio.
    target = b_paper.n_nodes
    best = min(
        ((i, j) for i in range(1, cells[0] + 1) for j in range(1, cells[1] + 1)),
        key=lambda ij: (
            abs((ij[0] + 1) * (ij[1] + 1) - target),
            abs(ij[0] / ij[1] - cells[0] / cells[1]),
        ),
    )
    g_eq = grid(best, spacing=spacing)
    c = f"{cells[0]}x{cells[1]}"
    return [
        _row(f"grid {c}", g),
        _row(f"beehive {c} (paper layout)", b_paper),
        _row(f"beehive, equal area ({b_area.cells[0]}x{b_area.cells[1]} index cells)", b_area),
        _row(f"grid, equal node count ({best[0]}x{best[1]})", g_eq),
    ]
