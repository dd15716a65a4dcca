"""mujoco: the material in MuJoCo's own elements (bodies, slide and hinge joints, tendons).

This module is light (no MuJoCo import): options, what the engine realises, and ``create``.
The MJCF text is written by ``mjcf`` (also behind ``springmesh export … --out x.xml``); the
realization and its measurements: docs/mujoco.md.
"""

from __future__ import annotations

import dataclasses

from springmesh.engines.protocol import EngineOptions, bouncing_part, distribution_version
from springmesh.errors import (
    ParameterError,
    UnsupportedSceneError,
    check_choice,
    check_int,
    check_positive,
    check_real,
)
from springmesh.scene import Scene

SUMMARY = "MuJoCo: nodes as bodies on slide (and hinge) joints, links as spatial and fixed tendons"
PACKAGE = "mujoco"
CAPABILITIES = (
    "runtime-edits",
    "kinematic-bodies",
    "kinematic-meshes",
    "kinematic-models",
    "tearing",
    "link-forces",
)

# The options under which the scripted grasp holds the cloth (the grasp uses them unless told
# otherwise): at the defaults the cloth's rotating nodes (1 cm colliders on 5 cm) are too stiff
# against their anchors for 4 substeps and blew up; at 8, MuJoCo's default contacts
# (time constant 0.02 s) let the corner creep out of the pads. Measured with these: lift 0.961
# of the command and 4.3 mm of slip on every preset.
GRASP_OPTIONS = {"substeps": 8, "contact_timeconst": 0.005, "noslip_iterations": 20}

INTEGRATORS = ("implicitfast", "implicit", "Euler", "RK4")
SOLVERS = ("Newton", "CG", "PGS")
CONES = ("pyramidal", "elliptic")


@dataclasses.dataclass(frozen=True)
class Options(EngineOptions):
    """MuJoCo's <option> settings.

    - ``integrator``: "implicitfast" (default) treats every damper (tendon, joint) implicitly;
      the material's dampers (c / m = 100 /s per link at the paper's values) make "Euler"
      unstable at dt = 0.01 (measured: the paper's workload blows up in 0.1 s).
    - ``substeps``: MuJoCo steps per scene step (its timestep is dt / substeps). MuJoCo's
      springs are explicit: on 20 m meshes under a cube, at the paper's dt 20 cells blew up
      under 1 kg and 10 cells lost 10 kg; at dt / 2 nodes at the cube's edge still flew off
      at 100 m/s under 10 kg (20 cells); at dt / 4 every case of 5-20 cells, 1 and 10 kg,
      rests within 0.02 % of the oracle (docs/mujoco.md).
    - ``solver``, ``iterations``, ``tolerance``: the contact solver (Newton: 1.3x CG, 1.8x
      PGS on the paper's workload, and PGS lost the cube there).
    - ``cone``: friction cone; ``noslip_iterations``: MuJoCo's post-pass against creep.
    - ``contact_timeconst`` [s] and ``contact_dampratio``: every contact's solref (MuJoCo's
      defaults; MuJoCo keeps the time constant >= 2 of its steps); ``contact_impedance``:
      solimp's dmax (MuJoCo's 0.95; nearer 1, contacts are harder and friction creeps less).
    """

    integrator: str = "implicitfast"
    substeps: int = 4
    solver: str = "Newton"
    iterations: int = 100
    tolerance: float = 1e-8
    cone: str = "pyramidal"
    noslip_iterations: int = 0
    noslip_tolerance: float = 1e-6
    impratio: float = 1.0
    contact_timeconst: float = 0.02
    contact_dampratio: float = 1.0
    contact_impedance: float = 0.95

    def __post_init__(self) -> None:
        check_choice("integrator", self.integrator, INTEGRATORS)
        check_int("substeps", self.substeps, 1)
        check_choice("solver", self.solver, SOLVERS)
        check_int("iterations", self.iterations, 1)
        check_positive("tolerance", self.tolerance, allow_zero=True)
        check_choice("cone", self.cone, CONES)
        check_int("noslip_iterations", self.noslip_iterations, 0)
        check_positive("noslip_tolerance", self.noslip_tolerance, allow_zero=True)
        check_positive("impratio", self.impratio)
        check_positive("contact_timeconst", self.contact_timeconst)
        check_positive("contact_dampratio", self.contact_dampratio)
        if not 0 < check_real("contact_impedance", self.contact_impedance) < 1:
            raise ParameterError(
                "contact_impedance", self.contact_impedance, "must be in (0, 1) (solimp's dmax)"
            )
        self._store_plain()


def version() -> str:
    return distribution_version(PACKAGE)


def settings(options: Options) -> str:
    """What the options mean, in words (for reports)."""
    return (
        f"{options.integrator} integrator, {options.substeps} substeps, {options.solver} "
        f"solver ({options.iterations} iterations), {options.cone} cone, "
        f"contact time constant {options.contact_timeconst:g} s"
    )


def check_scene(scene: Scene, options: Options) -> None:
    """Refuse, by name, what the MuJoCo realization cannot do."""
    what = bouncing_part(scene)
    if what is not None:
        raise UnsupportedSceneError(
            f"mujoco's contacts have no restitution coefficient: bounciness of {what} must be 0"
        )


def create(scene: Scene, options: Options):
    from springmesh.engines.mujoco.simulation import MujocoSimulation

    return MujocoSimulation(scene, options)
