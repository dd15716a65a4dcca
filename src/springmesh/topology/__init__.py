"""Procedural MSD topologies: pure numpy arrays, immutable, engine-free."""

from springmesh.topology._base import LINK_KIND_NAMES, LinkKind, Topology
from springmesh.topology.lattice import (
    KINDS,
    beehive,
    build,
    from_params,
    grid,
    multilayer,
    resolve_cells,
)
from springmesh.topology.stats import resource_stats, surface_area, table1

__all__ = [
    "KINDS",
    "LINK_KIND_NAMES",
    "LinkKind",
    "Topology",
    "beehive",
    "build",
    "from_params",
    "grid",
    "multilayer",
    "resolve_cells",
    "resource_stats",
    "surface_area",
    "table1",
]
