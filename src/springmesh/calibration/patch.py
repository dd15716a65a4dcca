"""The membrane constants measured on an engine: free patches under edge tractions.

A patch with no fixed node is loaded on its edges by the tractions of a uniform stress σ
(2x2, N/m). Each edge node takes the traction times its share of the edge. The engine runs
it to rest. The strain is then read, away from the edges, as the least-squares affine fit of
the displacements of the nodes in a gauge region.

Three load cases, as a materials laboratory runs them, give the constants:
- uniaxial stress along x: a strip 4 widths long (end effects decay within about a width),
  gauge in its middle quarter: E·t along x and ν_xy;
- the same strip along y: E·t along y;
- pure shear, tangential tractions on the four edges of a square, gauge in its middle half:
  G·t.

A strip of n cells is stiffer than the continuum by O(1/n): it has n + 1 rows of links
along its length for n cells of width. The measured constants converge to the homogenised
ones as the patch is refined (docs/calibration.md gives the figures).

With nothing fixed the patch is free to drift, but the loads balance, so it stays put. The
engine's own damping, or for msd its implicit step, brings it to rest.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from springmesh import engines
from springmesh.errors import SimulationError
from springmesh.material import Material
from springmesh.scene import Scene
from springmesh.topology import Topology

LOADS = {
    "uniaxial_x": np.array([[1.0, 0.0], [0.0, 0.0]]),
    "uniaxial_y": np.array([[0.0, 0.0], [0.0, 1.0]]),
    "shear": np.array([[0.0, 1.0], [1.0, 0.0]]),
}


def edge_forces(top: Topology, stress: np.ndarray) -> np.ndarray:
    """(N, 3) node forces [N] realising the uniform in-plane ``stress`` [N/m] on the four
    edges of ``top``, spread evenly over its layers."""
    p = top.positions
    forces = np.zeros((top.n_nodes, 3))
    tol = 1e-9 * top.spacing
    for axis, along in ((0, 1), (1, 0)):
        for side, sign in ((p[:, axis].min(), -1.0), (p[:, axis].max(), 1.0)):
            normal = np.zeros(2)
            normal[axis] = sign
            traction = stress @ normal  # [N/m]
            for layer in range(top.n_layers):
                on = np.flatnonzero((np.abs(p[:, axis] - side) <= tol) & (top.layer == layer))
                if len(on) < 2:
                    continue
                order = on[np.argsort(p[on, along])]
                s = p[order, along]
                share = np.empty(len(s))  # half the gap to each neighbour along the edge
                share[1:-1] = (s[2:] - s[:-2]) / 2
                share[0], share[-1] = (s[1] - s[0]) / 2, (s[-1] - s[-2]) / 2
                forces[order, :2] += share[:, None] * traction / top.n_layers
    return forces


def affine_strain(
    top: Topology, positions: np.ndarray, gauge: tuple[float, float] = (0.5, 0.5)
) -> np.ndarray:
    """(ε_xx, ε_yy, γ_xy) in the gauge region, the middle ``gauge`` fraction of the top
    layer's extent along x and y: the least-squares affine fit of the nodes' in-plane
    displacements."""
    p0 = top.positions
    lo, hi = p0[:, :2].min(axis=0), p0[:, :2].max(axis=0)
    mid = (lo + hi) / 2
    half = (hi - lo) * np.asarray(gauge) / 2 + 1e-9 * top.spacing
    inner = (top.layer == 0) & np.all(np.abs(p0[:, :2] - mid) <= half, axis=1)
    x = p0[inner, :2] - mid
    u = np.asarray(positions)[inner, :2] - p0[inner, :2]
    a = np.column_stack([x, np.ones(len(x))])
    coef, *_ = np.linalg.lstsq(a, u, rcond=None)  # u = x @ G^T + t: coef[:2] = G^T
    g = coef[:2].T
    return np.array([g[0, 0], g[1, 1], g[0, 1] + g[1, 0]])


@dataclasses.dataclass(frozen=True)
class PatchResult:
    engine: str
    membrane_stiffness_x: float  # E·t [N/m]
    membrane_stiffness_y: float
    poisson: float
    shear_stiffness: float  # G·t [N/m]
    strains: dict[str, list[float]]  # per load case: (ε_xx, ε_yy, γ_xy)
    stress: float  # the traction magnitude used [N/m]
    settled: bool

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def settle(
    sim, quantity: Callable[[np.ndarray], np.ndarray], tol: float, max_time: float
) -> tuple[np.ndarray, bool]:
    """Step 20 at a time until ``quantity(node positions)`` changes by at most ``tol`` of its
    largest magnitude; (its last value, whether it did within ``max_time``)."""
    last = None
    while sim.time < max_time:
        sim.step(20)
        pos = sim.state().node_positions
        if not np.isfinite(pos).all():
            raise SimulationError(f"{sim.engine} blew up at t={sim.time:.2f} s")
        value = quantity(pos)
        if last is not None and np.abs(value - last).max() <= tol * np.abs(value).max():
            return value, True
        last = value
    return last, False


# load case -> (cells along x and y in widths, gauge fractions along x and y)
CASES = {
    "uniaxial_x": ((4, 1), (0.25, 0.5)),
    "uniaxial_y": ((1, 4), (0.5, 0.25)),
    "shear": ((1, 1), (0.5, 0.5)),
}


def measure(
    kind: str,
    params: Mapping[str, Any],
    material: Material,
    width: int,
    stress: float,
    engine: str = "msd",
    options: Mapping[str, Any] | None = None,
    max_time: float = 60.0,
) -> PatchResult:
    """The three load cases on ``engine`` (with ``options``; default: the engine's
    PRECISE_OPTIONS), on patches of ``kind`` built with ``params`` (the builder's parameters
    but its size) ``width`` cells wide. ``stress`` [N/m] should strain
    the patch well under 1 % (the constants are small-strain ones)."""
    from springmesh import topology

    strains, settled = {}, True
    for name, ((ax, ay), gauge) in CASES.items():
        top = topology.build(kind, **{**params, "cells": (ax * width, ay * width)})
        # The answer is static, so the damping is chosen for a quick rest: the patch's
        # slowest mode, about (pi / n) sqrt(k/m) for n cells, critically damped by the links'
        # dampers (c proportional to k). The angular drives' damping follows (c r^2).
        n = max(top.cells)
        c = 2.0 * n * math.sqrt(material.k * material.node_mass) / math.pi
        mat = material.replace(fixed="none", node_gravity=False, c=c, angular_damping=None)
        opts = engines.precise_options(engine) if options is None else options
        sim = engines.build(Scene(top, mat), engine, opts)
        sim.set_node_forces(edge_forces(top, stress * LOADS[name]))
        # At rest when the gauge's strain changes by under 1e-5 of itself in 20 steps.
        strain, done = settle(
            sim, lambda p, top=top, gauge=gauge: affine_strain(top, p, gauge), 1e-5, max_time
        )
        settled &= done
        strains[name] = strain.tolist()
    ex, ey, sh = strains["uniaxial_x"], strains["uniaxial_y"], strains["shear"]
    return PatchResult(
        engine=engine,
        membrane_stiffness_x=stress / ex[0],
        membrane_stiffness_y=stress / ey[1],
        poisson=-ex[1] / ex[0],
        shear_stiffness=stress / sh[2],
        strains=strains,
        stress=stress,
        settled=settled,
    )
