"""msd: springmesh's own engine. Backward Euler as energy minimisation (Newton-PCG), exact
at rest, on the force laws of ``springmesh.links``.

This module is light (numba is imported by ``create``): options, what the engine realises,
and ``create``. The method and its measurements: docs/engine.md.
"""

from __future__ import annotations

import dataclasses
import logging

from springmesh.engines.protocol import EngineOptions, bouncing_part, distribution_version
from springmesh.errors import UnsupportedSceneError, check_bool, check_int, check_positive
from springmesh.scene import Scene

SUMMARY = "springmesh's implicit solver: backward Euler, Newton-PCG, penalty contact with friction"
PACKAGE = "numba"
CAPABILITIES = (
    "runtime-edits", "kinematic-bodies", "kinematic-paths", "tearing", "link-forces",
)  # fmt: skip


# Newton to round-off, in motion too: static measurements and the oracle checks.
PRECISE_OPTIONS = {"tolerance": 1e-10, "rtol": 0.0}


@dataclasses.dataclass(frozen=True)
class Options(EngineOptions):
    """msd options.

    - ``tolerance``: a step is solved when every unknown's residual, as a velocity (its
      block-Jacobi correction), is below this [m/s]; at rest the force left on a node is
      about tolerance * (its mass + dt * its dampers) / dt.
    - ``contact_stiffness``: a contact's penalty stiffness in units of the pair's reduced
      mass over dt^2 (100: a contact 100x stiffer than one step's inertia; the penetration
      under a load is about load / stiffness).
    - ``contact_penetration``: None, or a node's contact stiffens with its load: the last
      step's normal force over this fraction of the node radius (the penetration under a
      steady load), within 1-10x contact_stiffness. With contact_stiffness=10 and 0.01,
      Configurable Joint meshes step 1.2-1.5x faster (docs/msd.md).
    - ``rtol``: or below rtol times the step's largest velocity change (0: the absolute
      tolerance only). 1e-3 keeps the solve's error within about a tenth of backward
      Euler's own at dt = 0.01 while the mesh moves and steps Configurable Joint meshes
      1.3-1.4x faster; not the default, as fewer of the full reproduction's large SJ beds
      then settle within 60 s (docs/msd.md).
    - ``surface_contact``: boxes (their corners and edge midpoints) and spheres also meet the
      mesh's surface triangles, a shell of the node radius, with the force spread to the
      triangle's nodes: a load cannot slip between stretched nodes. Off: node spheres only,
      as PhysX and the paper.
    - ``max_newton`` and ``max_cg``: iteration caps; a step that hits them is counted as
      unconverged (``diagnostics``), never silently accepted as exact.
    """

    tolerance: float = 1e-6
    rtol: float = 0.0
    contact_stiffness: float = 100.0
    contact_penetration: float | None = None
    max_newton: int = 50
    max_cg: int = 1000
    surface_contact: bool = False

    def __post_init__(self) -> None:
        check_positive("tolerance", self.tolerance)
        check_positive("rtol", self.rtol, allow_zero=True)
        check_positive("contact_stiffness", self.contact_stiffness)
        if self.contact_penetration is not None:
            check_positive("contact_penetration", self.contact_penetration)
        check_int("max_newton", self.max_newton, 1)
        check_int("max_cg", self.max_cg, 1)
        check_bool("surface_contact", self.surface_contact)
        self._store_plain()


def version() -> str:
    """The solver is springmesh's own: its version is springmesh's (the package it needs,
    numba, is listed apart)."""
    return distribution_version("springmesh")


def settings(options: Options) -> str:
    """What the options mean, in words (for reports)."""
    return (
        f"backward Euler, Newton-PCG to {options.tolerance:g} m/s"
        + (f" or {options.rtol:g} of the step's velocity change, " if options.rtol else ", ")
        + f"contact stiffness {options.contact_stiffness:g} m/dt^2"
        + (", surface contact" if options.surface_contact else "")
    )


def check_scene(scene: Scene, options: Options) -> None:
    """Refuse, by name, what msd does not realise (yet)."""
    what = bouncing_part(scene)
    if what is not None:
        raise UnsupportedSceneError(f"msd's contacts are inelastic: bounciness of {what} must be 0")


def kernels_ready() -> bool | None:
    """Whether msd's compiled step is loaded in this process or in numba's cache for these
    sources (None: numba's cache cannot be asked). Where it is not, the first step compiles
    the kernels: about a minute on the development machine (docs/msd.md)."""
    from springmesh.engines.msd import step

    return True if step.advance.signatures else step.cached()


def create(scene: Scene, options: Options):
    from springmesh.engines.msd.simulation import MsdSimulation

    global _asked
    if not _asked:  # once a process (a batch builds many simulations before any step)
        _asked = True
        if kernels_ready() is False:
            logging.getLogger("springmesh").info(
                "msd: compiling its kernels for the first time (about a minute; cached afterwards)"
            )
    return MsdSimulation(scene, options)


_asked = False
