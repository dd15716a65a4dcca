"""`springmesh validate`: the lattice against continuum mechanics, case by case, at several
resolutions, on any engine.

Every case builds its lattice from the homogenised constants (calibration.homogenise), runs
it on the engine to rest (or, for the vibration, in time), and compares one number with the
theory's. Each states its source and its assumptions. Cases:

- ``patch``: uniaxial and shear tests of free patches (calibration.patch) against the
  homogenised E·t, ν and G·t;
- ``pressure``: an untensioned clamped circular membrane under a uniform load (a force on
  every node, as gravity on them would give). Centre deflection against Hencky's solution
  of Föppl's membrane equations, w0 = K(ν) a (q a / E t)^(1/3), K from the equations solved
  numerically here;
- ``point_load``: the same membrane under a central force. At ν = 1/3 Föppl's equations
  have the exact solution N_r = A r^(-2/3), w = C a (F / (E t a))^(1/3) (1 - (r/a)^(2/3)),
  C = 3 / (4π A), A = (9 / 64π²)^(1/3); C is fitted to the deflections away from the load;
- ``pretension``: a membrane under isotropic pretension T (links shorter than the spacing)
  and a small central force. The slope of w against ln r, against -F / (2π T);
- ``frequency``: a square pretensioned membrane released from a uniform load. Its
  fundamental frequency against sqrt(T / (2 ρ_A)) / L;
- ``cantilever``: a Configurable Joint sheet held by one edge under gravity. Tip deflection
  against q L^4 / (8 D);
- ``pad_bending``: a two-layer pad as the same cantilever, D by the parallel-axis rule.

The membranes are isotropic lattices (a grid with diagonals at k/2, ν = 1/3), Spring Joints
with the axial law. The patch uses the same lattice and reports E·t along x.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from springmesh import cases, engines
from springmesh.calibration.homogenise import Continuum, homogenise
from springmesh.errors import ParameterError, SimulationError
from springmesh.material import Material
from springmesh.scene import Scene
from springmesh.topology import Topology

AXIAL = dict(joint="spring", spring_model="axial", freeze_rotation=True)
RADIUS = 1.0  # the circular membranes' radius a [m]
TARGET = 0.02  # the membrane cases' target at >= 40 cells (issue: within 2 %)


# -- theory ---------------------------------------------------------------------------------


@functools.lru_cache(maxsize=32)
def hencky_coefficient(nu: float) -> float:
    """K(ν) of w0 = K a (q a / E t)^(1/3) for a clamped circular membrane under a uniform
    vertical load: Föppl's axisymmetric membrane equations (Hencky 1915) solved by shooting.
    With E t = q = a = 1, N_r'' = -3 N_r'/r - 1 / (8 N_r²), N_r'(0) = 0, and the clamped
    edge's (1 - ν) N_r + N_r' = 0 at r = 1; w0 = ∫ r / (2 N_r) dr. (A shooting solve takes
    most of a second: each ν is solved once.)"""
    from scipy.integrate import quad, solve_ivp
    from scipy.optimize import brentq

    r0 = 1e-7

    def shoot(n0: float):
        c = -1.0 / (32.0 * n0 * n0)  # the series N_r = n0 + c r²/2 near the centre
        return solve_ivp(
            lambda r, y: [y[1], -3.0 * y[1] / r - 1.0 / (8.0 * y[0] ** 2)],
            (r0, 1.0), [n0 + 0.5 * c * r0 * r0, c * r0], rtol=1e-12, atol=1e-14,
            dense_output=True,
        )  # fmt: skip

    def edge(n0: float) -> float:
        y = shoot(n0).y[:, -1]
        return (1.0 - nu) * y[0] + y[1]

    n0 = brentq(edge, 0.05, 5.0, xtol=1e-14)
    sol = shoot(n0)
    w0, _ = quad(lambda r: r / (2.0 * sol.sol(r)[0]), r0, 1.0, epsabs=1e-13, limit=200)
    return float(w0)


def point_load_coefficient() -> float:
    """C of w0 = C a (F / (E t a))^(1/3) at ν = 1/3: 3 / (4π A), A = (9 / 64π²)^(1/3)."""
    a = (9.0 / (64.0 * math.pi**2)) ** (1.0 / 3.0)
    return 3.0 / (4.0 * math.pi * a)


# -- running a lattice to rest ---------------------------------------------------------------


def _quick_damping(material: Material, n: int, omega: float = 0.0) -> Material:
    """Damping for a quick rest (the answers are static). In the plane: the slowest of n
    cells' modes, about (π/n) sqrt(k/m), critically damped by the links' dampers. Out of
    the plane, where axial dampers do nothing at first order: node drag 2 ω, critical for
    the slowest transverse mode ``omega`` [rad/s] (its estimate from the case's tension or
    bending stiffness)."""
    c = 2.0 * n * math.sqrt(material.k * material.node_mass) / math.pi
    return material.replace(c=c, angular_damping=None, linear_drag=2.0 * omega)


def _membrane_omega(tension: float, areal_density: float, radius: float) -> float:
    """The fundamental circular frequency of a clamped membrane, 2.405 sqrt(T/ρ_A) / a."""
    return 2.405 * math.sqrt(tension / areal_density) / radius


def _cantilever_omega(bending: float, areal_density: float, length: float) -> float:
    """The first bending mode of a cantilever, 3.516 sqrt(D / (ρ_A L^4))."""
    return 3.516 * math.sqrt(bending / areal_density) / length**2


def _settle(sim, forces: np.ndarray | None, max_time: float, tol: float = 1e-6) -> bool:
    """Step until no node moves by more than ``tol`` of the largest displacement in 20
    steps; whether it did within ``max_time``. (1e-6: well inside the cases' accuracy, and
    above the float32 noise of an engine such as PhysX, which never gets below 1e-7.)"""
    from springmesh.calibration.patch import settle

    if forces is not None:
        sim.set_node_forces(forces)
    ref = sim.scene.topology.positions
    return settle(sim, lambda p: p - ref, tol, max_time)[1]


def _uniform_load(top: Topology, held: np.ndarray, per_node: float) -> np.ndarray:
    """A downward force ``per_node`` [N] on every free node: a uniform load of per_node / A
    (the same as gravity on nodes of mass per_node / g, but the nodes keep their own mass,
    which keeps explicit engines' steps stable)."""
    forces = np.zeros((top.n_nodes, 3))
    forces[~np.asarray(held, bool), 2] = -per_node
    return forces


def _circular(n: int, prestrain: float = 0.0) -> tuple[Topology, np.ndarray]:
    """An isotropic grid of n x n cells over [-a, a]², the nodes at r >= a - s/2 pinned
    and the first ring of them moved onto the circle (so the membrane's radius is a). With
    ``prestrain`` every link's rest length is (1 - prestrain) of its length."""
    import springmesh as sm

    top = sm.grid((n, n), size=(2 * RADIUS, 2 * RADIUS), diagonal_factor=0.5)
    p = top.positions.copy()
    r = np.linalg.norm(p[:, :2], axis=1)
    pinned = r >= RADIUS - 0.5 * top.spacing
    # The first ring: pinned nodes linked to a free one, nearest the centre first; one that
    # would land on a node already moved there stays where it is.
    a, b = top.links[:, 0], top.links[:, 1]
    edge = np.zeros(top.n_nodes, bool)
    edge[a[pinned[a] & ~pinned[b]]] = True
    edge[b[pinned[b] & ~pinned[a]]] = True
    taken: set[tuple[float, float]] = set()
    for i in np.flatnonzero(edge)[np.argsort(r[edge])]:  # a ring of O(n) nodes
        q = p[i, :2] * RADIUS / r[i]
        key = (round(float(q[0]), 9), round(float(q[1]), 9))
        if key not in taken:
            taken.add(key)
            p[i, :2] = q
    top = top.with_positions(p)
    if prestrain:
        top = dataclasses.replace(top, rest_length=top.rest_length * (1.0 - prestrain))
    return top, pinned


def _centre(top: Topology) -> int:
    return int(np.argmin(np.linalg.norm(top.positions[:, :2], axis=1)))


# -- the cases --------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Case:
    name: str
    title: str
    quantity: str  # what is compared, with its unit
    source: str
    assumptions: str
    run: Callable[[int, str, Mapping[str, Any]], tuple[float, float]]  # cells -> (sim, theory)
    target: float | None = None  # the relative error aimed at, at >= 40 cells


def _membrane_material() -> Material:
    return Material(k=100.0, node_mass=0.01, friction=0.0, **AXIAL)


def _pressure(
    n: int, engine: str, options: Mapping[str, Any], sag: float = 0.05
) -> tuple[float, float]:
    top, pinned = _circular(n)
    mat = _membrane_material()
    c = homogenise(top, mat)
    et = c.youngs_x
    k_coef = hencky_coefficient(c.poisson)
    # A load that sags the centre by ``sag`` of the radius: small rotations (Föppl).
    q = et * (sag / k_coef) ** 3 / RADIUS
    # The load's own tension, about E t (w0/a)² / 2, sets the slowest transverse mode.
    omega = _membrane_omega(et * sag**2 / 2, c.areal_density, RADIUS)
    sim = engines.build(Scene(top, _quick_damping(mat, n, omega), pins=pinned), engine, options)
    if not _settle(sim, _uniform_load(top, pinned, q * c.area_per_node), 200.0):
        raise SimulationError("the pressurised membrane did not come to rest")
    w0 = -float(sim.state().node_positions[_centre(top), 2])
    return w0, k_coef * RADIUS * (q * RADIUS / et) ** (1 / 3)


def _point_load(
    n: int, engine: str, options: Mapping[str, Any], sag: float = 0.05
) -> tuple[float, float]:
    top, pinned = _circular(n)
    mat = _membrane_material()
    c = homogenise(top, mat)
    coef = point_load_coefficient()
    force = c.youngs_x * RADIUS * (sag / coef) ** 3
    forces = np.zeros((top.n_nodes, 3))
    forces[_centre(top), 2] = -force
    omega = _membrane_omega(c.youngs_x * sag**2 / 2, c.areal_density, RADIUS)
    sim = engines.build(Scene(top, _quick_damping(mat, n, omega), pins=pinned), engine, options)
    if not _settle(sim, forces, 300.0):
        raise SimulationError("the point-loaded membrane did not come to rest")
    # The constant C of w(r) = C a (F / (E t a))^(1/3) (1 - (r/a)^(2/3)), fitted away from
    # the load, where the lattice need not resolve the singular tension N_r ~ r^(-2/3).
    r, w = _profile(sim, pinned, n)
    shape = RADIUS * (force / (c.youngs_x * RADIUS)) ** (1 / 3) * (1 - (r / RADIUS) ** (2 / 3))
    return float(w @ shape / (shape @ shape)), coef


def _profile(sim, pinned: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(r, deflection) of the free nodes between 2.5 spacings and 0.7 a from the centre:
    where a membrane's profile is compared, away from the load and the edge."""
    top = sim.scene.topology
    p0 = top.positions
    r = np.linalg.norm(p0[:, :2], axis=1)
    ring = ~pinned & (r > 2.5 * top.spacing) & (r < 0.7 * RADIUS)
    if ring.sum() < 4:
        raise SimulationError(f"{n} cells: too coarse for the fit (under 4 nodes)")
    return r[ring], -(sim.state().node_positions[ring, 2] - p0[ring, 2])


def _exponent(run: Callable[..., tuple[float, float]]):
    """The exponent of a cube-root law measured: the case run at loads 1 and 8 (sags of 2.5
    and 5 % of a), log(w2 / w1) / log 8, against 1/3."""

    def measure(n: int, engine: str, options: Mapping[str, Any]) -> tuple[float, float]:
        (w1, t1), (w2, t2) = (run(n, engine, options, sag=sag) for sag in (0.025, 0.05))
        # Each run's simulated / theory is the deflection over load^(1/3) (the pressure's
        # theory is w0 itself; the point load's constant C has F^(1/3) divided out), so the
        # exponent is 1/3 plus how that ratio moves with the load.
        return math.log((w2 / t2) / (w1 / t1)) / math.log(8.0) + 1 / 3, 1 / 3

    return measure


PRESTRAIN = 0.01


def _tension(c: Continuum) -> float:
    """The membrane tension of an isotropic prestrain: (C11 + C12) ε0 [N/m]."""
    return float((c.membrane[0, 0] + c.membrane[0, 1]) * PRESTRAIN)


def _pretension(n: int, engine: str, options: Mapping[str, Any]) -> tuple[float, float]:
    top, pinned = _circular(n, PRESTRAIN)
    mat = _membrane_material()
    c = homogenise(_circular(8)[0], mat)
    t = _tension(c)
    force = 0.002 * 2 * math.pi * t * RADIUS  # a centre deflection of about 1 % of a
    forces = np.zeros((top.n_nodes, 3))
    forces[_centre(top), 2] = -force
    omega = _membrane_omega(t, c.areal_density, RADIUS)
    sim = engines.build(Scene(top, _quick_damping(mat, n, omega), pins=pinned), engine, options)
    if not _settle(sim, forces, 200.0):
        raise SimulationError("the pretensioned membrane did not come to rest")
    r, w = _profile(sim, pinned, n)
    slope = np.polyfit(np.log(r), w, 1)[0]  # w = F/(2πT) ln(a/r): slope -F/(2πT)
    return float(-slope), force / (2 * math.pi * t)


def _frequency(n: int, engine: str, options: Mapping[str, Any]) -> tuple[float, float]:
    import springmesh as sm

    side = 2.0
    top = sm.grid((n, n), size=(side, side), diagonal_factor=0.5)
    top = dataclasses.replace(top, rest_length=top.rest_length * (1.0 - PRESTRAIN))
    base = _membrane_material()
    c = homogenise(sm.grid((6, 6), spacing=top.spacing, diagonal_factor=0.5), base)
    t = _tension(c)
    # A fundamental period of 0.5 s, 50 steps: the masses that give it.
    rho = t / (2 * (2.0 * side) ** 2)  # f = sqrt(T / (2 rho)) / L = 2 Hz
    mat = base.replace(node_mass=rho * c.area_per_node, c=0.0)
    sim = engines.build(Scene(top, mat), engine, options)
    # The fundamental mode's shape. On a square grid under uniform tension the discrete sine
    # is an exact mode of the lattice too, so a load of this shape excites it alone, and the
    # displacements' projection on it is that mode's coordinate, whatever else moves.
    p = top.positions[:, :2] - top.positions[:, :2].min(axis=0)
    shape = np.sin(np.pi * p[:, 0] / side) * np.sin(np.pi * p[:, 1] / side)
    forces = np.zeros((top.n_nodes, 3))
    forces[:, 2] = -0.001 * t * c.area_per_node * shape
    sim.set_node_forces(forces)
    sim.step(200)  # not to rest (no damping): the release below starts from here
    sim.set_node_forces(None)
    z = []
    for _ in range(400):  # 4 s: 8 periods
        sim.step(1)
        z.append(float(shape @ sim.state().node_positions[:, 2]))
    z = np.asarray(z) - np.mean(z)
    up = np.flatnonzero((z[:-1] < 0) & (z[1:] >= 0))
    # Crossing times by linear interpolation between steps.
    tc = (up + (-z[up] / (z[up + 1] - z[up]))) * sim.scene.dt
    if len(tc) < 3:
        raise SimulationError("the membrane did not vibrate")
    f_sim = (len(tc) - 1) / (tc[-1] - tc[0])
    return float(f_sim), math.sqrt(t / (2 * rho)) / side


def cantilever_tip(
    top: Topology, base: Material, c: Continuum, n: int, engine: str, options: Mapping[str, Any]
) -> tuple[float, float]:
    """``top`` held along x = min under a uniform load (a force on every free node) for a tip
    deflection of 1 % of its length (small-deflection theory); (the top layer's mean tip
    deflection, q L^4 / (8 D))."""
    side = float(np.ptp(top.positions[:, 0]))
    q = 0.01 * 8 * c.bending_x / side**3
    omega = _cantilever_omega(c.bending_x, c.areal_density, side)
    mat = _quick_damping(base.replace(node_gravity=False), n, omega)
    sim = engines.build(Scene(top, mat), engine, options)
    # The layers share the load.
    load = _uniform_load(top, sim.scene.fixed, q * c.area_per_node / top.n_layers)
    if not _settle(sim, load, 200.0):
        raise SimulationError("the cantilever did not come to rest")
    tip = np.isclose(top.positions[:, 0], top.positions[:, 0].max()) & (top.layer == 0)
    w = -float((sim.state().node_positions[tip, 2] - top.positions[tip, 2]).mean())
    return w, q * side**4 / (8 * c.bending_x)


def _cantilever(n: int, engine: str, options: Mapping[str, Any]) -> tuple[float, float]:
    import springmesh as sm

    top = sm.grid((n, n), size=(1.0, 1.0), diagonal_factor=0.5)
    base = Material(joint="configurable", k=1000.0, node_mass=0.01, fixed="edge-xmin")
    c = homogenise(sm.grid((6, 6), spacing=top.spacing, diagonal_factor=0.5), base)
    return cantilever_tip(top, base, c, n, engine, options)


def _pad_bending(n: int, engine: str, options: Mapping[str, Any]) -> tuple[float, float]:
    import springmesh as sm

    kw = dict(layers=2, diagonal_factor=0.5, interlayer="vertical+4", separation=0.1)
    top = sm.multilayer((n, n), size=(1.0, 1.0), **kw)
    base = Material(k=1000.0, node_mass=0.01, fixed="edge-xmin", **AXIAL)
    c = homogenise(sm.multilayer((6, 6), spacing=top.spacing, **kw), base)
    return cantilever_tip(top, base, c, n, engine, options)


@functools.lru_cache(maxsize=16)
def _patch_run(n: int, engine: str, options_json: str):
    """The three patch tests once per resolution and engine, for the three patch cases."""
    import springmesh as sm
    from springmesh.calibration.patch import measure

    mat = _membrane_material()
    params = dict(spacing=0.1, diagonal_factor=0.5)
    closed = homogenise(sm.grid((6, 6), **params), mat)
    opts = json.loads(options_json)
    return measure("grid", params, mat, n, 0.002 * closed.youngs_x, engine, opts), closed


def _patch(which: str):
    def run(n: int, engine: str, options: Mapping[str, Any]) -> tuple[float, float]:
        r, closed = _patch_run(n, engine, json.dumps(dict(options), sort_keys=True))
        return {
            "youngs": (r.membrane_stiffness_x, closed.youngs_x),
            "poisson": (r.poisson, closed.poisson),
            "shear": (r.shear_stiffness, closed.shear),
        }[which]

    return run


FOPPL = "Föppl's membrane equations for moderate rotations (Föppl 1907)"
CASES: dict[str, Case] = {
    c.name: c
    for c in (
        Case("patch", "free patch in uniaxial tension", "E·t along x [N/m]",
             "lattice homogenisation (Cauchy-Born), springmesh.calibration.homogenise",
             "a strip 4 widths long, gauge in its middle quarter; small strain (0.2 %)",
             _patch("youngs")),
        Case("patch_poisson", "free patch in uniaxial tension", "ν_xy",
             "lattice homogenisation (Cauchy-Born)",
             "the same strip: -ε_yy / ε_xx in the gauge", _patch("poisson")),
        Case("patch_shear", "free patch in pure shear", "G·t [N/m]",
             "lattice homogenisation (Cauchy-Born)",
             "a square, tangential tractions on its four edges, gauge in its middle half",
             _patch("shear")),
        Case("pressure", "clamped circular membrane, uniform load", "centre deflection [m]",
             "Hencky, H. (1915), Über den Spannungszustand in kreisrunden Platten mit "
             "verschwindender Biegungssteifigkeit, Z. Math. Phys. 63, 311-317; K(ν) "
             "computed here from " + FOPPL + " (K(0.3) = 0.653, Hencky's value)",
             "no pretension, no bending stiffness, a vertical (dead) load, w0 = 5 % of a",
             _pressure, TARGET),
        Case("pressure_law", "clamped circular membrane, uniform load: the cube-root law",
             "exponent of w0 against q", "Hencky (1915): w0 ∝ q^(1/3)",
             "loads 1 and 8 (w0 = 2.5 and 5 % of a)", _exponent(_pressure), TARGET),
        Case("point_load", "clamped circular membrane, central force",
             "C of w = C a (F / (E t a))^(1/3) (1 - (r/a)^(2/3))",
             "Schwerin, E. (1929), Über Spannungen und Formänderungen kreisringförmiger "
             "Membranen, ZAMM 9, 482-483; at ν = 1/3 " + FOPPL + " have the exact "
             "solution N_r = A r^(-2/3)",
             "no pretension, the force on the centre node, w0 = 5 % of a; C fitted to the "
             "deflections over 2.5 spacings < r < 0.7 a (the lattice does not resolve the "
             "singular tension at the load)", _point_load,
             TARGET),
        Case("point_load_law", "clamped circular membrane, central force: the F^(1/3) law",
             "exponent of the fitted profile against F", "Schwerin (1929): w ∝ F^(1/3)",
             "forces 1 and 8 (w0 = 2.5 and 5 % of a)", _exponent(_point_load), TARGET),
        Case("pretension", "pretensioned circular membrane, central force",
             "F / (2π T): the slope of w against -ln r [m]",
             "linear membrane theory: T ∇²w = -F δ, w = F / (2π T) ln(a / r)",
             "isotropic prestrain 1 %, T = (C11 + C12) ε0; w at most 1 % of a; fitted "
             "over 2.5 spacings < r < 0.7 a", _pretension, TARGET),
        Case("frequency", "square pretensioned membrane, free vibration",
             "fundamental frequency [Hz]",
             "the wave equation on a square: f11 = sqrt(T / (2 ρ_A)) / L",
             "isotropic prestrain 1 %, edges fixed, released from a small load of the "
             "mode's own shape, undamped links; upward zero crossings of the mode's "
             "coordinate (the displacements projected on it) over 4 s", _frequency,
             TARGET),
        Case("cantilever", "Configurable Joint sheet held by one edge",
             "tip deflection [m]",
             "Euler-Bernoulli cantilever under a uniform load: w = q L^4 / (8 D)",
             "D = D11 of the homogenised angular drives (node rotations follow the slope); "
             "ν = 0 so no anticlastic coupling; tip deflection 1 % of L", _cantilever),
        Case("pad_bending", "two-layer pad held by one edge", "tip deflection [m]",
             "Euler-Bernoulli cantilever, w = q L^4 / (8 D), D by the parallel-axis rule",
             "layers 0.1 L apart, interlayer vertical+4; the interlayer shear is not in "
             "the theory (it adds deflection)", _pad_bending),
    )
}  # fmt: skip


def run_case(
    name: str, cells: Sequence[int], engine: str = "msd", options: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """One case at every resolution: rows of (cells, simulated, theory, relative error),
    the observed order of convergence between the last two, and whether it meets its
    target at the finest resolution >= 40 cells."""
    if name not in CASES:
        raise ParameterError("case", name, "must be one of " + ", ".join(CASES))
    case = CASES[name]
    opts = engines.precise_options(engine) if options is None else dict(options)
    rows = []
    for n in cells:
        try:
            sim, theory = case.run(int(n), engine, opts)
            rows.append({"cells": int(n), "simulated": sim, "theory": theory,
                         "error": sim / theory - 1.0})  # fmt: skip
        except SimulationError as e:
            rows.append({"cells": int(n), "simulated": None, "theory": None, "error": None,
                         "failed": str(e)})  # fmt: skip
    ok = [r for r in rows if r["error"] is not None]
    order = None
    if len(ok) >= 2 and ok[-1]["error"] and ok[-2]["error"]:
        e1, e2 = abs(ok[-2]["error"]), abs(ok[-1]["error"])
        if e1 > 0 and e2 > 0:
            order = math.log(e1 / e2) / math.log(ok[-1]["cells"] / ok[-2]["cells"])
    fine = [r for r in ok if r["cells"] >= 40]
    met = None
    if case.target is not None and fine:
        met = abs(fine[-1]["error"]) <= case.target
    return {
        "name": case.name, "title": case.title, "quantity": case.quantity,
        "source": case.source, "assumptions": case.assumptions, "engine": engine,
        "options": opts, "rows": rows, "order": order, "target": case.target, "met": met,
    }  # fmt: skip


# -- the suite and its report ---------------------------------------------------------------

DEFAULT_CELLS = (5, 10, 20, 40)


def run(
    out: str | os.PathLike,
    engine: str = "msd",
    options: Mapping[str, Any] | None = None,
    cells: Sequence[int] = DEFAULT_CELLS,
    only: Sequence[str] | None = None,
    progress: bool = True,
    workers: int = 1,
) -> Path:
    """Every case (or those named in ``only``) at every resolution on ``engine``, ``workers``
    at once; ``out/validation.md`` with plots, and one record per case in
    ``out/validation/`` (``springmesh.cases``: a rerun with the same inputs reuses it)."""
    names = list(CASES) if only is None else list(only)
    for name in names:
        if name not in CASES:
            raise ParameterError("case", name, "must be one of " + ", ".join(CASES))
    cells = [int(c) for c in cells]
    for c in cells:
        if not 2 <= c <= 200:
            raise ParameterError("cells", c, "must be from 2 to 200 per side")
    opts = engines.precise_options(engine) if options is None else dict(options)
    full = engines.make_options(engine, opts).to_dict()  # a bad option is refused here
    store = cases.Store(out, "validation").prepare()
    todo = [
        cases.Case("validate", {"case": name, "engine": engine, "options": full, "cells": cells},
                   VALIDATION_VERSION, name=f"{name}_{engine}")
        for name in names
    ]  # fmt: skip

    def done(case: cases.Case, result: dict[str, Any], reused: bool) -> None:
        if progress and not reused:
            print(f"validate: {case.inputs['case']} on {engine} at {cells} cells: done",
                  file=sys.stderr, flush=True)  # fmt: skip

    results = cases.run(todo, _run_one, store, on_done=done, workers=workers)
    return write_report([results[c.key] for c in todo], Path(out))


def _run_one(inputs: Mapping[str, Any]) -> dict[str, Any]:
    return run_case(inputs["case"], inputs["cells"], inputs["engine"], inputs["options"])


VALIDATION_VERSION = 1


def write_report(results: Sequence[dict[str, Any]], out: Path) -> Path:
    from springmesh.io import atomic_write_text

    engine = results[0]["engine"] if results else "?"
    lines = [
        f"# Validation of the lattice against continuum mechanics ({engine})",
        "",
        "Each case compares one simulated number with the theory's at several resolutions "
        "(cells per side). The error is simulated / theory - 1; the order is the observed "
        "order of convergence between the two finest resolutions. Written by "
        "`springmesh validate`.",
        "",
        "| case | quantity | cells | error | order | target at >= 40 cells |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        ok = [x for x in r["rows"] if x["error"] is not None]
        last = ok[-1] if ok else None
        target = "—" if r["target"] is None else (
            f"{r['target']:.0%}: " + ("met" if r["met"] else "not met" if r["met"] is not None
                                      else "no run >= 40")
        )  # fmt: skip
        lines.append(
            f"| {r['name']} | {r['quantity']} | {last['cells'] if last else '—'} | "
            f"{_pct(last['error']) if last else 'failed'} | {_num(r['order'])} | {target} |"
        )
    for r in results:
        lines += ["", f"## {r['name']}: {r['title']}", "", f"- Source: {r['source']}.",
                  f"- Assumptions: {r['assumptions']}.", "",
                  "| cells | simulated | theory | error |", "|---|---|---|---|"]  # fmt: skip
        for x in r["rows"]:
            if x["error"] is None:
                lines.append(f"| {x['cells']} | failed: {x.get('failed', '')} | | |")
            else:
                lines.append(f"| {x['cells']} | {x['simulated']:.6g} | {x['theory']:.6g} | "
                             f"{_pct(x['error'])} |")  # fmt: skip
        plot = _plot(r, out)
        if plot:
            lines += ["", f"![{r['name']}]({plot})"]
    path = out / "validation.md"
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def _pct(v: float) -> str:
    return f"{100 * v:+.2f} %"


def _num(v: float | None) -> str:
    return "—" if v is None else f"{v:.2f}"


def _plot(result: dict[str, Any], out: Path) -> str | None:
    """Simulated and theory against cells, and |error| against cells (log-log)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from springmesh.io import atomic_write_bytes

    ok = [x for x in result["rows"] if x["error"] is not None]
    if not ok:
        return None
    n = [x["cells"] for x in ok]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4))
    a1.plot(n, [x["simulated"] for x in ok], "o-", label="simulated")
    a1.plot(n, [x["theory"] for x in ok], "k--", label="theory")
    a1.set_xlabel("cells per side")
    a1.set_ylabel(result["quantity"])
    a1.legend(fontsize=7)
    a2.loglog(n, [max(abs(x["error"]), 1e-16) for x in ok], "o-")
    a2.set_xlabel("cells per side")
    a2.set_ylabel("|relative error|")
    if result["target"] is not None:
        a2.axhline(result["target"], color="g", ls=":", label="target")
        a2.legend(fontsize=7)
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
    fig.suptitle(f"{result['name']}: {result['title']} ({result['engine']})", fontsize=9)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    name = f"validation_{result['name']}.png"
    atomic_write_bytes(out / name, buf.getvalue())
    return name
