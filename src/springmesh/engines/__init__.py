"""Engines: each turns a Scene into a Simulation (see engines.protocol). A registry by name.

An engine is a folder here whose ``__init__`` imports nothing heavy and provides:

- ``Options``: a frozen dataclass of its typed options (a subclass of EngineOptions);
- ``SUMMARY`` and ``PACKAGE`` (the distribution it needs, for a one-line "not installed");
- ``version() -> str``, ``CAPABILITIES`` (names from engines.protocol.CAPABILITIES);
- ``check_scene(scene, options)``: raise UnsupportedSceneError naming what it cannot realise;
- ``create(scene, options) -> Simulation``: import the engine's package and build;
- optionally the attributes of ``OPTIONAL`` (option sets that reports compare, the options
  of precise measurements and of grasps, the options in words), read through ``variants``,
  ``precise_options``, ``grasp_options`` and ``settings``: nothing else asks for them.

Adding an engine is adding its folder and a line in ``_MODULES``; see docs/architecture.md.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
from collections.abc import Mapping
from types import ModuleType
from typing import Any, Protocol

from springmesh.engines.protocol import (
    CAPABILITIES,
    EngineOptions,
    KinematicBodies,
    KinematicMeshes,
    KinematicModels,
    KinematicPaths,
    LinkForces,
    RuntimeEdits,
    Simulation,
    State,
    Tearing,
    capabilities_of,
    distribution_version,
    step_along,
)
from springmesh.errors import EngineUnavailableError, ParameterError, check_choice
from springmesh.scene import Scene

# name -> module of the engine's folder (imported on demand).
_MODULES: dict[str, str] = {
    "physx": "springmesh.engines.physx",
    "msd": "springmesh.engines.msd",
    "mujoco": "springmesh.engines.mujoco",
}
ENGINES: tuple[str, ...] = tuple(_MODULES)
DEFAULT_ENGINE = "physx"


def engine_module(name: str) -> ModuleType:
    """The engine's folder module (light: its options, checks and facts, not its package)."""
    check_choice("engine", name, ENGINES)
    return importlib.import_module(_MODULES[name])


def available(name: str) -> bool:
    """Whether the engine's package is installed."""
    return importlib.util.find_spec(engine_module(name).PACKAGE) is not None


def make_options(name: str, options: EngineOptions | Mapping[str, Any] | None = None) -> Any:
    """Typed options of engine ``name`` from an instance, a mapping (CLI, records) or None."""
    cls = engine_module(name).Options
    if options is None:
        return cls()
    if isinstance(options, cls):
        return options
    if isinstance(options, EngineOptions):
        raise ParameterError("options", type(options).__name__, f"must be {name}'s options")
    if not isinstance(options, Mapping):
        raise ParameterError("options", options, "must be engine options or a mapping")
    check_option_names(name, options)
    return cls(**options)


def check_option_names(name: str, options: Mapping[str, Any], label: str | None = None) -> None:
    """Refuse the first key of ``options`` that is not an option of engine ``name``, naming
    the options it has. ``label``: the prefix the caller spells the key with
    ("engine.options" in a study file: "engine.options.KEY"); None: "NAME option"."""
    fields = [f.name for f in dataclasses.fields(engine_module(name).Options)]
    for key, value in options.items():
        if key not in fields:
            allowed = ", ".join(sorted(fields)) or "none"
            if label is None:
                raise ParameterError(
                    f"{name} option", key, f"is not an option (options: {allowed})"
                )
            raise ParameterError(f"{label}.{key}", value, f"is not an option of {name} ({allowed})")


def check_scene(scene: Scene, engine: str = DEFAULT_ENGINE, options: Any = None) -> None:
    """Raise UnsupportedSceneError if ``engine`` cannot realise ``scene`` (nothing is built)."""
    engine_module(engine).check_scene(scene, make_options(engine, options))


def build(
    scene: Scene,
    engine: str = DEFAULT_ENGINE,
    options: EngineOptions | Mapping[str, Any] | None = None,
) -> Simulation:
    """Build a simulation of ``scene`` in the named engine, with its typed ``options``."""
    mod = engine_module(engine)
    opts = make_options(engine, options)
    mod.check_scene(scene, opts)
    if not available(engine):
        raise EngineUnavailableError(
            f"engine {engine!r} needs the Python package {mod.PACKAGE!r}, which is not installed"
        )
    return mod.create(scene, opts)


class EngineModule(Protocol):
    """What an engine's folder module provides (the checklist in docs/architecture.md); the
    optional attributes are in OPTIONAL, read only through the functions below."""

    SUMMARY: str
    PACKAGE: str
    CAPABILITIES: tuple[str, ...]
    Options: type[EngineOptions]

    def version(self) -> str: ...

    def check_scene(self, scene: Scene, options: Any) -> None: ...

    def create(self, scene: Scene, options: Any) -> Simulation: ...


# An engine module's optional attributes and what their absence means: VARIANTS, option sets
# that reports compare (Fig. 4); PRECISE_OPTIONS, those a precise static measurement needs
# (calibration); GRASP_OPTIONS, those that hold a cloth by friction (grasps, task envs);
# REPORT_NOTES, what a report says under an experiment's table when the engine ran it;
# settings(options), the options in words for reports.
OPTIONAL: dict[str, Any] = {"VARIANTS": (), "PRECISE_OPTIONS": {}, "GRASP_OPTIONS": {},
                            "REPORT_NOTES": {}, "settings": None}  # fmt: skip


def _optional(name: str, attribute: str) -> Any:
    return getattr(engine_module(name), attribute, OPTIONAL[attribute])


def variants(name: str) -> tuple[dict[str, Any], ...]:
    """The option sets engine ``name`` is compared in (its VARIANTS; () if none)."""
    return tuple(dict(v) for v in _optional(name, "VARIANTS"))


def grasp_options(name: str) -> dict[str, Any]:
    """The options engine ``name`` holds a cloth by friction with ({} if its defaults do)."""
    return dict(_optional(name, "GRASP_OPTIONS"))


def report_note(name: str, experiment: str) -> str:
    """What the report says under ``experiment``'s table when engine ``name`` ran it ("")."""
    return str(_optional(name, "REPORT_NOTES").get(experiment, ""))


def precise_options(name: str) -> dict[str, Any]:
    """The options engine ``name`` runs a precise static measurement with ({} if it names
    none): what calibration's patch tests use unless told otherwise."""
    return dict(_optional(name, "PRECISE_OPTIONS"))


def settings(name: str, options: EngineOptions | Mapping[str, Any] | None = None) -> str:
    """The engine's own words for what ``options`` mean (its optional ``settings``), or ""."""
    describe_options = _optional(name, "settings")
    return describe_options(make_options(name, options)) if describe_options else ""


def describe(name: str) -> dict[str, Any]:
    """What the engine is: summary, its version, the package it needs and that package's
    version, capabilities, options and defaults."""
    mod = engine_module(name)
    ok = available(name)
    return {
        "engine": name,
        "summary": mod.SUMMARY,
        "package": mod.PACKAGE,
        "available": ok,
        "version": mod.version() if ok else None,
        "package_version": distribution_version(mod.PACKAGE) if ok else None,
        "capabilities": list(mod.CAPABILITIES),
        "options": mod.Options().to_dict(),
    }


__all__ = [
    "CAPABILITIES",
    "DEFAULT_ENGINE",
    "ENGINES",
    "EngineModule",
    "EngineOptions",
    "KinematicBodies",
    "KinematicMeshes",
    "KinematicModels",
    "KinematicPaths",
    "LinkForces",
    "OPTIONAL",
    "RuntimeEdits",
    "Simulation",
    "State",
    "Tearing",
    "available",
    "build",
    "capabilities_of",
    "check_option_names",
    "check_scene",
    "describe",
    "engine_module",
    "grasp_options",
    "make_options",
    "precise_options",
    "report_note",
    "settings",
    "step_along",
    "variants",
]
