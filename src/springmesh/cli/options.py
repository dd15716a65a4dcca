"""Options shared by several commands, each defined once.

A command takes a group of options by a decorator that adds them to its signature and
hands the command what they describe: ``topology_options`` -> ``topology`` (a Topology),
``material_options`` -> ``material`` (a Material), ``engine_options`` -> ``engine`` and
``engine_opts`` (typed options of that engine).
"""

import functools
import inspect
import json
from collections.abc import Callable
from enum import StrEnum
from typing import Annotated, Any

import typer

from springmesh import topology as tp
from springmesh.engines import DEFAULT_ENGINE, ENGINES, make_options
from springmesh.errors import ParameterError
from springmesh.material import COLLIDERS, FIXED, JOINTS, SPRING_MODELS, Material


class Kind(StrEnum):
    grid = "grid"
    beehive = "beehive"
    multilayer = "multilayer"


KindArg = Annotated[Kind, typer.Argument(help="Topology: grid, beehive or multilayer.")]
KindOrPreset = Annotated[
    Kind | None,
    typer.Argument(help="Topology: grid, beehive or multilayer (or give --preset)."),
]
JsonOut = Annotated[bool, typer.Option("--json", help="Machine-readable JSON on stdout.")]


def _opt(help_text: str, *decls: str) -> Any:
    return typer.Option(*decls, help=help_text)


# name, type, default, help. Help is plain text (the app has no rich markup): units stay.
TOPOLOGY_OPTIONS: list[tuple[str, Any, Any, str]] = [
    ("cells", tuple[int, int] | None, None, "Cells per side, x y (nodes per side = cells+1)."),
    ("size", tuple[float, float] | None, None, "Base B and height H [m]."),
    ("spacing", float | None, None, "Node spacing S [m] (default 1)."),
    ("connectivity", int, 8, "Grid connectivity: 4 or 8."),
    ("layout", str, "paper", "Beehive layout: paper or area."),
    ("layers", int, 2, "Multilayer: layer count L."),
    ("separation", float | None, None, "Multilayer: separation D [m]."),
    ("interlayer", str | None, None, "Multilayer: vertical, vertical+4, vertical+8, vertical+6."),
    ("base", str, "grid", "Multilayer: layers are grid or beehive."),
    ("diagonal_factor", float, tp.lattice.SQRT2, "Stiffness factor of grid diagonals."),
]

# The defaults are the Material's own (read from it, never restated).
_MAT = Material()
MATERIAL_OPTIONS: list[tuple[str, Any, Any, str]] = [
    ("joint", str, _MAT.joint, "Joint: " + ", ".join(JOINTS) + "."),
    ("spring_model", str, _MAT.spring_model,
     "Spring Joint semantics: " + ", ".join(SPRING_MODELS) + "."),
    ("k", float, _MAT.k, "Link stiffness [N/m]."),
    ("c", float, _MAT.c, "Link damping [N s/m]."),
    ("node_mass", float, _MAT.node_mass, "Node mass [kg]."),
    ("radius", float | None, _MAT.collider_radius,
     "Node collider radius [m] (default: the spacing)."),
    ("friction", float, _MAT.friction, "Node friction."),
    ("node_gravity", bool, _MAT.node_gravity, "Gravity on the nodes."),
    ("fixed", str, _MAT.fixed, "Fixed nodes: " + ", ".join(FIXED) + "."),
    ("freeze_rotation", bool, _MAT.freeze_rotation, "Lock free nodes' rotation."),
    ("colliders", str, _MAT.colliders, "Node colliders on " + " or ".join(COLLIDERS) + " layers."),
    ("material", list[str] | None, None, "Any other material parameter, KEY=VALUE (repeat)."),
]  # fmt: skip
# Command-line names that differ from the Material's field names.
_MATERIAL_FIELD = {"radius": "collider_radius"}

ENGINE_OPTIONS: list[tuple[str, Any, Any, str]] = [
    ("engine", str, DEFAULT_ENGINE, "Engine: " + ", ".join(ENGINES) + " (springmesh engines)."),
    ("engine_option", list[str] | None, None, "An engine option, KEY=VALUE (repeat)."),
]


def parse_assignments(name: str, items: list[str]) -> dict[str, Any]:
    """``key=value`` strings to a dict, values parsed as JSON where they can be."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ParameterError(name, item, "must be KEY=VALUE")
        try:
            out[key.replace("-", "_")] = json.loads(raw)
        except json.JSONDecodeError:
            out[key.replace("-", "_")] = raw
    return out


def parse_engine_assignments(name: str, items: list[str]) -> dict[str, dict[str, Any]]:
    """``ENGINE:KEY=VALUE`` strings (options for several engines at once) to a dict of each
    engine's options, values parsed as in :func:`parse_assignments`."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        engine, sep, assignment = item.partition(":")
        if not sep:
            raise ParameterError(name, item, "must be ENGINE:KEY=VALUE")
        out.setdefault(engine, {}).update(parse_assignments(name, [assignment]))
    return out


def _with_options(
    options: list[tuple[str, Any, Any, str]],
    make: Callable[[dict[str, Any]], dict[str, Any]],
    defaults: dict[str, Any],
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """A decorator adding ``options`` to a command's signature; ``make`` turns their values
    into the keyword arguments the command receives."""
    unknown = set(defaults) - {name for name, *_ in options}
    if unknown:
        raise TypeError(f"unknown option defaults: {sorted(unknown)}")

    def decorate(fn: Callable[..., Any]) -> Callable[..., Any]:
        sig = inspect.signature(fn, eval_str=True)
        produced = set(make({n: defaults.get(n, d) for n, _, d, _ in options}))
        kept = [p for p in sig.parameters.values() if p.name not in produced]
        added = [
            inspect.Parameter(
                name,
                inspect.Parameter.KEYWORD_ONLY,
                default=defaults.get(name, default),
                annotation=Annotated[typ, _opt(help_text)],
            )
            for name, typ, default, help_text in options
        ]

        @functools.wraps(fn)
        def command(**kwargs: Any) -> Any:
            values = {name: kwargs.pop(name) for name, *_ in options}
            return fn(**kwargs, **make(values))

        command.__signature__ = sig.replace(parameters=kept + added)  # type: ignore[attr-defined]
        return command

    return decorate


def _topology(v: dict[str, Any]) -> dict[str, Any]:
    return {"topology_params": v}


def topology_options(**defaults: Any):
    """Adds the topology options; the command gets ``topology_params`` (build with
    :func:`build_topology` and its ``kind`` argument)."""
    return _with_options(TOPOLOGY_OPTIONS, _topology, defaults)


def build_topology(kind: Kind | str, params: dict[str, Any]) -> tp.Topology:
    return tp.build(str(kind), **params)


def _material(v: dict[str, Any]) -> dict[str, Any]:
    params = {_MATERIAL_FIELD.get(k, k): x for k, x in v.items() if k != "material"}
    params.update(parse_assignments("--material", v["material"] or []))
    return {"material": params}


def material_options(**defaults: Any):
    """Adds the material options; the command gets ``material``: the Material's parameters
    (make it with ``Material().replace(**material)``, where a bad value names itself)."""
    return _with_options(MATERIAL_OPTIONS, _material, defaults)


def _engine(v: dict[str, Any]) -> dict[str, Any]:
    # Engine-specific settings (PhysX's profile, msd's tolerance, ...) only as the engine's
    # own options: --engine-option KEY=VALUE, checked against that engine's Options.
    opts = parse_assignments("--engine-option", v["engine_option"] or [])
    return {"engine": v["engine"], "engine_opts": opts}


def engine_options(**defaults: Any):
    """Adds --engine and --engine-option; the command gets ``engine`` and
    ``engine_opts`` (a dict, checked by :func:`checked_engine_options`)."""
    return _with_options(ENGINE_OPTIONS, _engine, defaults)


PresetOpt = Annotated[
    str | None,
    typer.Option(
        help="Start from a named set-up: paper-bed, cloth (free, on the ground, calibrated "
        "cotton) or foam-pad; the flags given override it (docs/presets.md)."
    ),
]


def apply_preset(
    ctx: typer.Context,
    preset: str | None,
    kind: Any,
    topology_params: dict[str, Any],
    material: dict[str, Any],
    load: tuple[float, float],
    ground: float | None = None,
) -> tuple[str, tuple[float, float], float | None]:
    """The topology kind, the load (cube mass, edge) and the ground's height (or None), with
    the preset's set-up wherever the command line did not set them; ``topology_params`` and
    ``material`` are filled in place the same way (a flag given, or a --material KEY=VALUE,
    wins). Without a preset the kind is needed, and the rest is returned as given."""
    if preset is None:
        if kind is None:
            raise ParameterError(
                "kind", None, "give a topology (grid, beehive, multilayer) or --preset"
            )
        return str(kind), load, ground
    from springmesh import presets

    s = presets.setup(preset)

    def given(name: str) -> bool:
        source = ctx.get_parameter_source(name)
        return source is not None and source.name not in ("DEFAULT", "DEFAULT_MAP")

    if kind is not None and given("kind") and str(kind) != s.kind:
        raise ParameterError(
            "kind", str(kind), f"--preset {preset} is a {s.kind}: give that, or no topology"
        )
    for key, value in s.topology.items():
        if not given(key):
            topology_params[key] = value
    assigned = set(parse_assignments("--material", ctx.params.get("material") or []))
    cli_name = {v: k for k, v in _MATERIAL_FIELD.items()}
    for field, value in s.material.items():
        option = cli_name.get(field, field)
        flag = option in {n for n, *_ in MATERIAL_OPTIONS} and given(option)
        if not flag and field not in assigned:
            material[field] = value
    if not given("cube_mass"):  # the preset's load, or none
        load = s.cube if s.cube is not None else (0.0, load[1])
    return s.kind, load, s.ground if ground is None else ground


def checked_engine_options(engine: str, opts: dict[str, Any]) -> dict[str, Any]:
    """The engine's full typed options as a dict; raises ParameterError naming a bad one."""
    return make_options(engine, opts).to_dict()
