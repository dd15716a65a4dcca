"""Writes examples/indentation.csv: a synthetic force-indentation curve of a known pad, for
`springmesh calibrate --fit` (and its test, which recovers the two stiffnesses below).

Run: .venv/bin/python examples/make_indentation.py
"""

from pathlib import Path

import numpy as np

from springmesh.calibration.fit import Indentation, simulate

K, K_INTERLAYER = 200.0, 100.0  # the known pad [N/m]
NOISE = 0.002  # relative, Gaussian, seed 1: a good load cell

setup = Indentation()  # a 10 cm pad, 2 cm thick, 8 cells, 3 layers; a 2 cm flat punch
depths = np.linspace(0.0004, 0.004, 10)
forces = simulate(setup, K, K_INTERLAYER, depths, "msd")
forces *= 1 + NOISE * np.random.default_rng(1).standard_normal(len(forces))
lines = [
    "# Synthetic: springmesh.calibration.fit.Indentation() defaults, engine msd,",
    f"# k = {K:g} N/m, k_interlayer = {K_INTERLAYER:g} N/m, {NOISE:.1%} noise (seed 1).",
    "# springmesh calibrate --fit examples/indentation.csv",
    "depth,force",
    *(f"{d:.6g},{f:.8g}" for d, f in zip(depths, forces, strict=True)),
]
Path(__file__).with_name("indentation.csv").write_text("\n".join(lines) + "\n")
