"""PhysX 5 through SAPIEN: the paper's model, nodes as rigid bodies and links as PhysX joints.

This module is light (no SAPIEN import): options, what the engine realises, and ``create``,
which imports the realization in ``simulation.py``.
"""

from __future__ import annotations

import dataclasses

from springmesh.engines.protocol import EngineOptions, distribution_version
from springmesh.errors import UnsupportedSceneError, check_choice
from springmesh.scene import Scene

SUMMARY = "PhysX 5 through SAPIEN: nodes as rigid bodies, links as distance or D6 joints"
PACKAGE = "sapien"
CAPABILITIES = (
    "runtime-edits", "kinematic-bodies", "kinematic-meshes", "tearing", "link-forces",
)  # fmt: skip
# Option sets that reports run side by side where an experiment compares solver settings.
VARIANTS: tuple[dict, ...] = ({"profile": "unity"}, {"profile": "accurate"})


PRECISE_OPTIONS = {"profile": "accurate"}  # the most solver iterations it offers
# A grip force needs TGS: between two kinematic pads, PGS 6/1 squeezes a 10 g node with at
# most 6-8 N before it pushes the node out (the contact force comes from the solver's
# iterations, not from a law of the depth); TGS 32/4 holds 20, 50 and 100 N to 0.1 %
# (docs/grippers.md).
GRASP_OPTIONS = {"profile": "accurate"}
# What the report says under an experiment's table when this engine ran it.
REPORT_NOTES = {
    "fig4": "Under PGS with 6 iterations a stiff, heavily damped joint delivers only part of "
    "its stiffness (docs/engine.md), which hides most of the CJ's bending stiffness; TGS "
    "with 32 iterations shows it.",
}


@dataclasses.dataclass(frozen=True)
class EngineProfile:
    """PhysX solver settings. Bodies and shapes get them one by one; the scene at creation."""

    name: str
    tgs: bool  # TGS solver (else PGS)
    position_iterations: int
    velocity_iterations: int
    contact_offset: float  # [m]
    sleep_threshold: float  # mass-normalised kinetic energy below which a body sleeps
    bounce_threshold: float  # [m/s], relative speed below which contacts do not bounce
    max_depenetration_velocity: float  # [m/s]
    max_angular_velocity: float  # [rad/s]


PROFILES = {
    # The original project's Unity settings (../shared/reference/unity-original.md).
    "unity": EngineProfile("unity", False, 6, 1, 0.01, 0.005, 2.0, 10.0, 7.0),
    # More accurate: TGS, more iterations, no sleeping, no angular speed cap.
    "accurate": EngineProfile("accurate", True, 32, 4, 0.01, 0.0, 2.0, 10.0, 100.0),
}


SPRING_JOINTS = ("distance", "d6")


@dataclasses.dataclass(frozen=True)
class Options(EngineOptions):
    """PhysX options: the solver ``profile`` ("unity": the original's PGS 6/1 and sleeping;
    "accurate": TGS 32/4, no sleeping), and how Unity's Spring Joint is built
    (``spring_joint``): "distance", the original's distance joint with coincident anchors
    (off the parent's centre), or "d6", a D6 joint with both anchors at the node centres and
    linear drives towards the start offset: the same spring k (d - d0) beyond the dead band,
    which PGS solves (docs/engine.md), without the tolerance's dead band."""

    profile: str = "unity"
    spring_joint: str = "distance"

    def __post_init__(self) -> None:
        check_choice("profile", self.profile, tuple(PROFILES))
        check_choice("spring_joint", self.spring_joint, SPRING_JOINTS)
        self._store_plain()


def version() -> str:
    return distribution_version(PACKAGE)


def settings(options: Options) -> str:
    """What the options mean for the solver, in words (for reports)."""
    p = PROFILES[options.profile]
    s = (
        f"{'TGS' if p.tgs else 'PGS'}, {p.position_iterations}/{p.velocity_iterations} "
        f"iterations, sleep threshold {p.sleep_threshold:g}"
    )
    if options.spring_joint == "d6":
        s += "; Unity's Spring Joints as D6 linear drives (anchors at the node centres)"
    return s + (": the original project's settings" if options.profile == "unity" else "")


def check_scene(scene: Scene, options: Options) -> None:
    """Refuse, by name, what the PhysX realization cannot do."""
    if scene.material.strain_dependent:
        raise UnsupportedSceneError(
            "physx cannot realise strain-dependent links (strain_stiffening, strain_damping): "
            "SAPIEN sets a joint's stiffness one joint at a time, so every step would be a "
            "Python loop over every link; use the msd engine"
        )


def create(scene: Scene, options: Options):
    from springmesh.engines.physx.simulation import PhysxSimulation

    return PhysxSimulation(scene, options)
