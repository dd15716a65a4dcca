"""Named set-ups: a whole scene's starting point, so that a first export or simulation is the
thing a user meant (a cloth to grasp, a pad to press) rather than the paper's bed.

- ``paper-bed``: the paper's experiment: a 20 × 20 m Spring Joint bed, its perimeter fixed,
  no gravity on the nodes, node spheres as wide as the spacing, a 10 kg cube of 4 m.
- ``cloth``: a free 40 × 40 cm cotton cloth lying on the ground: gravity on the nodes, thin
  contact spheres (a quarter of the spacing), Configurable Joints calibrated from the
  ``cotton`` material preset (E, ν, t and bending, ``springmesh.calibration``).
- ``foam-pad``: a 10 × 10 × 5 cm polyurethane foam pad on a table (its bottom layer held),
  calibrated from the ``foam`` preset, a 0.2 kg probe of 2 cm on it; its node mass raised to
  k·dt² so that contacts hold the probe (a pressed pad is quasi-static).

Each is engine-free: ``scene(name)`` is a Scene for any engine (``engines.build``), and the CLI
takes ``--preset NAME`` on ``export``, ``simulate`` and ``view``, its flags overriding what
they name. The calibrated materials are stiff for their light nodes, as real cloth is:
dt·√(k/m) is 35 for the cloth, which only the implicit ``msd`` engine steps stably at the
paper's dt (the others say so in their diagnostics).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

from springmesh.errors import check_choice
from springmesh.material import Material
from springmesh.scene import DT, Box, Ground, Scene
from springmesh.topology import Topology, build


@dataclasses.dataclass(frozen=True)
class Setup:
    """A named starting point: a topology, a material, a ground and a load."""

    name: str
    summary: str
    kind: str  # the topology's kind
    topology: dict[str, Any]  # its builder's parameters
    material: dict[str, Any]  # Material fields
    ground: float | None = None  # the ground's height [m]; None: no ground
    cube: tuple[float, float] | None = None  # the load's (mass [kg], edge [m]); None: none

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _paper_bed() -> Setup:
    return Setup(
        "paper-bed",
        "the paper's experiment: a 20 x 20 m Spring Joint bed under a 10 kg cube of 4 m",
        "grid",
        {"cells": (20, 20), "size": (20.0, 20.0)},
        {"joint": "spring", "spring_model": "unity", "freeze_rotation": True},
        cube=(10.0, 4.0),
    )


def free_cloth(material: str, spacing: float, radius: float) -> dict[str, Any]:
    """The Material fields of a calibrated preset's cloth (``springmesh calibrate --list``) on
    a grid of ``spacing``, lying free on the ground: nothing fixed, gravity on its nodes,
    contact spheres of ``radius``, friction 0.6. The ``cloth`` set-up and the cloth task
    environments are made this way."""
    from springmesh.calibration import PRESETS, calibrate

    p = PRESETS[check_choice("material", material, tuple(PRESETS))]
    cal = calibrate(p.target, "grid", spacing, joint=p.joint)
    return {**cal.material, "fixed": "none", "node_gravity": True,
            "collider_radius": radius, "friction": 0.6}  # fmt: skip


def _cloth() -> Setup:
    spacing = 0.02
    radius = spacing / 4
    material = free_cloth("cotton", spacing, radius)
    return Setup(
        "cloth",
        "a free 40 x 40 cm cotton cloth on the ground (calibrated: E t = 2 kN/m, 200 g/m^2)",
        "grid",
        {"cells": (20, 20), "size": (0.4, 0.4)},
        material,
        ground=-radius,
    )


def _foam_pad() -> Setup:
    from springmesh.calibration import PRESETS, calibrate

    cal = calibrate(PRESETS["foam"].target, "multilayer", 0.01)
    material = dict(cal.material)
    # The foam's own node mass (2.5e-5 kg) makes contact penalties that scale with it (msd's,
    # 100 m/dt^2) too soft for a probe: it sank 2 cm, 204 % of the node radius. A pad pressed
    # is quasi-static, so the mass is raised to k dt^2, one step's inertia equal to k, as the
    # indentation fit does (calibration.fit).
    material.update(
        fixed="none", freeze_bottom_layer=True,
        node_mass=max(material["node_mass"], material["k"] * DT * DT),
    )  # fmt: skip
    top = {k: v for k, v in cal.topology.items() if k not in ("kind", "spacing")}
    return Setup(
        "foam-pad",
        "a 10 x 10 x 5 cm polyurethane foam pad on a table (E = 50 kPa), a 0.2 kg probe on it",
        "multilayer",
        {"cells": (10, 10), "size": (0.1, 0.1), **top},
        material,
        cube=(0.2, 0.02),
    )


_MAKERS = {"paper-bed": _paper_bed, "cloth": _cloth, "foam-pad": _foam_pad}
NAMES: tuple[str, ...] = tuple(_MAKERS)


@functools.cache
def setup(name: str) -> Setup:
    """The set-up called ``name`` (one of NAMES); a bad name is refused by name."""
    return _MAKERS[check_choice("preset", name, NAMES)]()


def topology(name: str) -> Topology:
    s = setup(name)
    return build(s.kind, **s.topology)


def material(name: str, **changes: Any) -> Material:
    """The set-up's material, with ``changes`` (Material fields) applied."""
    return Material().replace(**{**setup(name).material, **changes})


def scene(name: str, **changes: Any) -> Scene:
    """The set-up as a Scene for any engine; ``changes`` go to its material."""
    s = setup(name)
    objects = (Box(edge=s.cube[1], mass=s.cube[0], name="cube"),) if s.cube else ()
    ground = Ground(height=s.ground) if s.ground is not None else None
    return Scene(topology(name), material(name, **changes), objects, ground=ground)
