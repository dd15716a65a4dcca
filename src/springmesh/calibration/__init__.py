"""Between springs and materials (docs/calibration.md).

- ``homogenise``: a lattice's effective continuum constants (membrane stiffness, Poisson's
  ratio, shear and bending stiffness, areal density), from the links' force laws;
- ``calibrate``: the springs for a material's E, t, ν, ρ (and D), checked by homogenising
  what it chose, with what the lattice cannot represent said plainly;
- ``presets``: a cotton cloth, a silicone sheet, a foam pad, with their sources;
- ``patch``: the membrane constants measured on an engine, by uniaxial and shear tests of
  free patches.
"""

from springmesh.calibration.calibrate import Calibration, Target, calibrate
from springmesh.calibration.homogenise import Continuum, homogenise
from springmesh.calibration.presets import PRESETS, Preset, preset

__all__ = [
    "PRESETS",
    "Calibration",
    "Continuum",
    "Preset",
    "Target",
    "calibrate",
    "homogenise",
    "preset",
]
