"""The scene the grasp demo works on: a free cloth lying on the ground."""

from __future__ import annotations

import numpy as np

from springmesh.material import Material
from springmesh.scene import Ground, Scene
from springmesh.topology import grid


def cloth_scene(
    cells: tuple[int, int] = (10, 10),
    size: tuple[float, float] = (0.5, 0.5),
    k: float = 50.0,
    c: float = 1.0,
    node_mass: float = 0.01,
    radius: float = 0.01,
    friction: float = 0.6,
    joint: str = "configurable",
) -> Scene:
    """A free cloth lying on the ground, stable at the paper's dt = 0.01 s (dt*sqrt(k/m) < 1)."""
    top = grid(cells, size)
    mat = Material(
        k=k, c=c, joint=joint, node_mass=node_mass, collider_radius=radius, friction=friction,
        node_gravity=True, fixed="none",
    )  # fmt: skip
    return Scene(top, mat, ground=Ground(height=-radius, friction=friction))


def corner_node(scene: Scene) -> int:
    """The top-layer node farthest along +x+y: the corner the demo grasps."""
    p = scene.topology.positions
    top = scene.topology.layer == 0
    score = np.where(top, p[:, 0] + p[:, 1], -np.inf)
    return int(np.argmax(score))
