"""A few common materials, as starting points: measure your own where it matters.

Each preset is a Target (bulk constants and a thickness), the topology and joint that suit
it, and where its numbers come from. The values are typical, not a specification: woven
fabrics and foams vary several-fold between products.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from springmesh.calibration.calibrate import Target
from springmesh.errors import check_choice


@dataclasses.dataclass(frozen=True)
class Preset:
    name: str
    summary: str
    target: Target
    topology: str
    joint: str
    spacing: float  # a sensible node spacing for a robot-scale piece [m]
    source: str

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset(
            "cotton",
            "a plain-woven cotton cloth, 200 g/m², 0.5 mm thick",
            # E·t = 2 kN/m, and B = 1e-5 N m, a shirting-weight fabric's bending rigidity.
            Target(youngs=4.0e6, thickness=5e-4, poisson=0.3, density=400.0, bending=1.0e-5),
            "grid",
            "configurable",
            0.02,
            "Kawabata, S. (1980), The Standardization and Analysis of Hand Evaluation, "
            "2nd ed., Textile Machinery Society of Japan: KES-F tensile and bending "
            "ranges for cotton shirting. Orders of magnitude; a fabric's are "
            "strongly anisotropic and nonlinear",
        ),
        Preset(
            "silicone",
            "a soft silicone rubber sheet (Ecoflex 00-30 class), 2 mm thick",
            # Rubber is nearly incompressible (ν → 0.5); 0.45 is the nearest a lattice gets.
            Target(youngs=6.9e4, thickness=2e-3, poisson=0.45, density=1070.0),
            "grid",
            "configurable",
            0.01,
            "Smooth-On, Ecoflex Series technical bulletin: 100 % modulus 10 psi "
            "(69 kPa), specific gravity 1.07. A secant modulus at 100 % strain, used "
            "as the small-strain E",
        ),
        Preset(
            "foam",
            "a flexible polyurethane foam pad, 30 kg/m³, 5 cm thick",
            Target(youngs=5.0e4, thickness=0.05, poisson=0.3, density=30.0),
            "multilayer",
            "spring",
            0.01,
            "Gibson, L. J. and Ashby, M. F. (1997), Cellular Solids, 2nd ed., Cambridge "
            "University Press: flexible open-cell foams, E of 10-100 kPa at this "
            "density, ν near 0.3",
        ),
    )
}


def preset(name: str) -> Preset:
    check_choice("preset", name, tuple(PRESETS))
    return PRESETS[name]
