"""Small topologies and scenes shared by several test modules."""

import numpy as np

from springmesh import engines
from springmesh.topology import LinkKind, Topology


def vertical_chain(n: int, spacing: float = 1.0) -> Topology:
    """n nodes hanging straight down from node 0 (the one fixed node), a link between
    neighbours."""
    pos = np.zeros((n, 3))
    pos[:, 2] = -spacing * np.arange(n)
    links = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)
    return Topology(
        kind="grid", positions=pos, layer=np.zeros(n), grid_index=np.zeros((n, 2)),
        perimeter=np.arange(n) == 0, links=links,
        link_kind=np.full(n - 1, LinkKind.STRAIGHT), rest_length=np.full(n - 1, spacing),
        stiffness_factor=np.ones(n - 1), link_layer=np.zeros(n - 1),
        triangles=np.zeros((0, 3)), triangle_layer=np.zeros(0), spacing=spacing, cells=(1, n - 1),
    )  # fmt: skip


class PlainSimulation:
    """Another engine's simulation: the Simulation protocol and no capability (wraps one)."""

    engine = "plain"
    MEMBERS = ("options", "scene", "objects", "time", "step", "state", "contact_forces",
               "set_node_forces", "node_forces")  # fmt: skip

    def __init__(self, sim: engines.Simulation) -> None:
        self._sim = sim

    def __getattr__(self, name: str):
        if name in self.MEMBERS:
            return getattr(self._sim, name)
        raise AttributeError(name)
