"""Fitting a pad's springs to a measured force-indentation curve, with the engine in the loop.

The experiment: a pad (a multilayer lattice whose bottom layer lies on a table) is pressed
at its centre by a flat square punch to a series of depths. At each depth the engine runs
to rest, and the punch's contact force is read. That is the curve F(d).

The fit: least squares on F, over the link stiffness k (the interlayer stiffness
following in a given ratio), or over k and the ratio k_interlayer / k.
- At rest, scaling every stiffness by α scales every force by α (only the contact penalty
  does not scale). So for a given ratio β = k_interlayer / k the best scale is a linear
  least-squares answer.
- The ratio is found by a bounded one-dimensional search on log β.
- A few passes refine the scale with the contact included.
- The uncertainty comes from the Jacobian of the curve in (log k, log k_interlayer) at the
  answer, σ² (JᵀJ)⁻¹ with σ² the residual variance.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from springmesh import engines
from springmesh.errors import ParameterError, SimulationError, check_int, check_positive
from springmesh.material import Material
from springmesh.scene import Scene

MAX_POINTS = 10_000


@dataclasses.dataclass(frozen=True)
class Indentation:
    """The experiment's set-up: a square pad on a table, a flat square punch at its centre."""

    size: float = 0.1  # the pad's side [m]
    thickness: float = 0.02  # [m]
    cells: int = 8  # per side
    layers: int = 3
    punch: float = 0.02  # the punch's edge [m]
    # [kg]; None: k dt², so that one step's inertia m/dt² equals k. At rest the mass does
    # not matter, but an engine's contact penalty may scale with it (msd's: 100 m/dt²), and
    # then every force of the pad, contacts included, scales with the stiffness.
    node_mass: float | None = None
    radius_factor: float = 0.25  # node collider radius / spacing: the surface's roughness

    def __post_init__(self) -> None:
        for name in ("size", "thickness", "punch", "radius_factor"):
            check_positive(name, getattr(self, name))
        if self.node_mass is not None:
            check_positive("node_mass", self.node_mass)
        check_int("cells", self.cells, 2)
        check_int("layers", self.layers, 2)
        if self.cells > 60 or self.layers > 20:
            raise ParameterError("cells", self.cells, "a fit runs many curves: at most 60 "
                                 "cells and 20 layers")  # fmt: skip
        if self.punch >= self.size:
            raise ParameterError("punch", self.punch, f"must be smaller than the pad ({self.size})")

    def topology(self):
        import springmesh as sm

        return sm.multilayer((self.cells, self.cells), size=(self.size, self.size),
                             layers=self.layers,
                             separation=self.thickness / (self.layers - 1))  # fmt: skip

    def material(self, k: float, k_interlayer: float, base: Material | None = None) -> Material:
        from springmesh.scene import DT

        spacing = self.size / self.cells  # the lattice's, without building it again
        mass = k * DT * DT if self.node_mass is None else self.node_mass
        m = (base or Material(spring_model="axial", freeze_rotation=True)).replace(
            k=k, k_interlayer=k_interlayer, node_mass=mass, fixed="none",
            freeze_bottom_layer=True, collider_radius=self.radius_factor * spacing,
            friction=0.0, node_gravity=False,
        )  # fmt: skip
        # Damping for a quick rest (the answer is static): the slowest in-plane mode
        # critically damped; the vertical links damp the vertical motion.
        return m.replace(c=2.0 * self.cells * math.sqrt(k * mass) / math.pi)


def simulate(
    setup: Indentation,
    k: float,
    k_interlayer: float,
    depths: Sequence[float],
    engine: str = "msd",
    options: Mapping[str, Any] | None = None,
    base: Material | None = None,
) -> np.ndarray:
    """The punch's force [N] at each depth [m] (depths in increasing order), at rest."""
    top = setup.topology()
    mat = setup.material(k, k_interlayer, base)
    opts = engines.precise_options(engine) if options is None else options
    sim = engines.build(Scene(top, mat), engine, opts)
    if not isinstance(sim, engines.KinematicBodies):
        raise ParameterError("engine", engine, "has no kinematic bodies to indent with")
    half = setup.punch / 2
    touch = float(top.positions[:, 2].max()) + mat.radius(top) + half  # box centre at contact
    box = sim.add_kinematic_box((half, half, half), (0.0, 0.0, touch + 1e-3 * setup.size))
    step_limit = 0.05 * top.spacing  # the punch moves at most this far per step
    out = []
    for d in depths:
        target = touch - float(d)
        z = float(sim.kinematic_poses()[box, 2])
        for zz in np.linspace(z, target, max(1, math.ceil(abs(z - target) / step_limit)) + 1)[1:]:
            sim.set_kinematic_target(box, (0.0, 0.0, zz))
            sim.step(1)
        out.append(_rest_force(sim, box, target))
    return np.asarray(out)


def _rest_force(sim, box: int, z: float, max_steps: int = 20_000) -> float:
    last = None
    for _ in range(max_steps // 10):
        sim.set_kinematic_target(box, (0.0, 0.0, z))
        sim.step(10)
        f = float(sim.kinematic_contact_forces()[0][box, 2])
        if not math.isfinite(f):
            raise SimulationError(f"the indentation blew up at t={sim.time:.2f} s")
        if last is not None and abs(f - last) <= 1e-8 * max(abs(f), 1e-300):
            return f
        last = f
    raise SimulationError("the pad did not come to rest under the punch")


@dataclasses.dataclass(frozen=True)
class FitResult:
    k: float
    k_interlayer: float
    sigma_k: float  # one standard deviation [N/m]
    sigma_k_interlayer: float
    rms_residual: float  # [N]
    relative_residual: float  # rms residual / rms force
    depths: list[float]
    measured: list[float]
    simulated: list[float]
    curves: int  # simulated curves the fit took

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def fit(
    depths: Sequence[float],
    forces: Sequence[float],
    setup: Indentation,
    engine: str = "msd",
    options: Mapping[str, Any] | None = None,
    base: Material | None = None,
    ratio: float | None = None,
    bounds: tuple[float, float] = (1e-3, 1e3),
) -> FitResult:
    """k and k_interlayer of ``setup``'s pad that best give ``forces`` at ``depths``.
    ``ratio``: k_interlayer / k held fixed (only k is fitted); None: fitted too, searched
    within ``bounds``. One indentation curve determines the ratio weakly (see
    docs/calibration.md): its uncertainty says how weakly."""
    from scipy.optimize import minimize_scalar

    d = np.asarray(depths, float)
    f = np.asarray(forces, float)
    count = [0]

    def curve(k: float, kv: float) -> np.ndarray:
        count[0] += 1
        return simulate(setup, k, kv, d, engine, options, base)

    # A first scale from the stiffest point: F ~ k d (to order one).
    scale = float(f[-1] / d[-1])

    def best_scale(beta: float, k: float) -> tuple[float, float]:
        g = curve(k, beta * k)
        alpha = float(g @ f / (g @ g))
        return alpha * k, float(np.sum((alpha * g - f) ** 2))

    if ratio is None:
        lo, hi = (math.log(b) for b in bounds)
        res = minimize_scalar(lambda lb: best_scale(math.exp(lb), scale)[1], bounds=(lo, hi),
                              method="bounded", options={"xatol": 1e-6})  # fmt: skip
        beta = math.exp(res.x)
    else:
        beta = check_positive("ratio", ratio)
    k = best_scale(beta, scale)[0]
    for _ in range(4):  # the contact penalty does not scale: refine the scale with it
        k_new = best_scale(beta, k)[0]
        if abs(k_new / k - 1) < 1e-9:
            break
        k = k_new
    kv = beta * k
    g = curve(k, kv)
    r = g - f
    n_par = 1 if ratio is not None else 2
    s2 = float(r @ r) / max(len(f) - n_par, 1)
    # The Jacobian in log-parameters, by differences of 1 %; with a fixed ratio k and
    # k_interlayer move together.
    dk = (curve(k * 1.01, kv * (1.01 if ratio is not None else 1.0)) - g) / math.log(1.01)
    cols = [dk] if ratio is not None else [dk, (curve(k, kv * 1.01) - g) / math.log(1.01)]
    jac = np.column_stack(cols)
    try:
        sig = np.sqrt(np.maximum(np.diag(s2 * np.linalg.inv(jac.T @ jac)), 0.0))
    except np.linalg.LinAlgError:
        sig = np.full(n_par, math.inf)
    sig_k = float(sig[0] * k)
    sig_kv = float(sig[0] * kv) if ratio is not None else float(sig[1] * kv)
    rms = math.sqrt(float(r @ r) / len(f))
    return FitResult(
        k=k, k_interlayer=kv, sigma_k=sig_k, sigma_k_interlayer=sig_kv,
        rms_residual=rms, relative_residual=rms / math.sqrt(float(f @ f) / len(f)),
        depths=d.tolist(), measured=f.tolist(), simulated=g.tolist(), curves=count[0],
    )  # fmt: skip


def read_curve(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(depths [m], forces [N]) from a CSV with a header naming the columns ``depth`` and
    ``force``; lines starting with # are comments. Depths increasing, forces finite."""
    from springmesh.io import read_text

    p = Path(path)
    text = read_text(p, "fit", "UTF-8 CSV")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    rows = list(csv.reader(lines))
    if not rows:
        raise ParameterError("fit", str(p), "has no rows")
    header = [h.strip().lower() for h in rows[0]]
    if "depth" not in header or "force" not in header:
        raise ParameterError("fit", str(p), f"needs columns depth and force (has {header})")
    if len(rows) - 1 > MAX_POINTS:
        raise ParameterError("fit", str(p), f"has more than {MAX_POINTS} points")
    i, j = header.index("depth"), header.index("force")
    try:
        d = np.array([float(r[i]) for r in rows[1:]])
        f = np.array([float(r[j]) for r in rows[1:]])
    except (ValueError, IndexError):
        raise ParameterError("fit", str(p), "has a row that is not two numbers") from None
    if len(d) < 3:
        raise ParameterError("fit", str(p), "needs at least 3 points to fit 2 parameters")
    if not (np.isfinite(d).all() and np.isfinite(f).all()):
        raise ParameterError("fit", str(p), "has a value that is not finite")
    if not (d[0] > 0 and np.all(np.diff(d) > 0)):
        raise ParameterError("fit", str(p), "depths must be > 0 and increasing")
    return d, f


def plot(result: FitResult, path: str | Path) -> None:
    """Measured against simulated, written atomically (PNG)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from springmesh.io import atomic_write_bytes

    fig, ax = plt.subplots(figsize=(5, 3.5))
    d = 1e3 * np.asarray(result.depths)
    ax.plot(d, result.measured, "o", label="measured")
    label = f"fit: k = {result.k:.4g} N/m, k_interlayer = {result.k_interlayer:.4g} N/m"
    ax.plot(d, result.simulated, "-", label=label)
    ax.set_xlabel("indentation depth [mm]")
    ax.set_ylabel("force [N]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
