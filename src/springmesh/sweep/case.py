"""One case of a study: build its scene, run it to rest on its engine, measure.

``run`` is what a worker executes: a pure function of the case's JSON inputs, returning a
JSON row. A case that diverges or whose inputs an engine refuses is a row with its reason,
not an exception: the study goes on.
"""

from __future__ import annotations

import math
import platform
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from springmesh.errors import ParameterError, SimulationError, SpringmeshError


def named(section: str, make: Callable[[], Any]) -> Any:
    """Run ``make``; a ParameterError from it names its key inside ``section`` (a study's
    dotted key: ``material.k``)."""
    try:
        return make()
    except ParameterError as e:
        if e.name.startswith(section):
            raise
        raise ParameterError(f"{section}.{e.name}", e.value, e.allowed) from None
    except SpringmeshError as e:
        raise ParameterError(section, "...", str(e)) from None


def build_topology(params: Mapping[str, Any]):
    """A case's topology from its parameters (as :func:`study.resolve_inputs` spells them)."""
    from springmesh.topology.lattice import BUILDERS

    p = dict(params)
    kind = p.pop("kind")
    try:
        return BUILDERS[kind](**p)
    except ParameterError as e:
        raise ParameterError(f"topology.{e.name}", e.value, e.allowed) from None


def build_scene(inputs: Mapping[str, Any], topology: Any = None):
    """The Scene of a case (``topology``: already built, to skip building it again)."""
    from springmesh.material import Material
    from springmesh.scene import Box, Scene

    top = topology if topology is not None else build_topology(inputs["topology"])
    mat = named("material", lambda: Material().replace(**inputs["material"]))
    load = inputs["load"]
    mass = named("load", lambda: _mass(load["mass"]))
    objects = (named("load", lambda: Box(edge=load["edge"], mass=mass)),) if mass > 0 else ()
    return Scene(top, mat, objects)


def _mass(value: Any) -> float:
    from springmesh.errors import check_positive

    return check_positive("mass", value, allow_zero=True)


# name -> (unit, what it is, f(context) -> value). A context holds the scene, the final state,
# the run's Result and the simulation.
Measurement = tuple[str, str, Callable[[dict[str, Any]], Any]]


def _max_strain(ctx: dict[str, Any]) -> float:
    from springmesh import measure

    top = ctx["scene"].topology
    if not top.n_links:
        return 0.0
    e = measure.link_elongation(top.links, top.rest_length, ctx["state"].node_positions)
    return float(np.max(np.abs(e) / top.rest_length))


def _oracle(ctx: dict[str, Any]) -> dict[str, Any]:
    """The static oracle of the scene, of its link model, under at most one box (computed
    once per case, on demand)."""
    if "oracle" not in ctx:
        from springmesh import oracle
        from springmesh.scene import Box

        scene = ctx["scene"]
        ok = len(scene.objects) <= 1 and all(isinstance(o, Box) for o in scene.objects)
        ctx["oracle"] = oracle.solve(scene) if ok else None
    return ctx["oracle"]


def _oracle_d_mean(ctx: dict[str, Any]) -> float | None:
    o = _oracle(ctx)
    return None if o is None else o.d_mean


def _oracle_rel_err(ctx: dict[str, Any]) -> float | None:
    o = _oracle(ctx)
    if o is None or not o.d_mean > 0:
        return None
    return ctx["result"].d_mean / o.d_mean - 1.0


def _penetration(ctx: dict[str, Any]) -> float | None:
    return (ctx["result"].diagnostics or {}).get("max_penetration")


MEASUREMENTS: dict[str, Measurement] = {
    "d_mean": ("m", "mean downward deflection of the free nodes", lambda c: c["result"].d_mean),
    "k_eq": ("N/m", "m g / D_mean of the load", lambda c: c["result"].k_eq),
    "max_deflection": ("m", "largest downward node displacement",
                       lambda c: c["result"].max_deflection),
    "contact_force": ("N", "upward contact force on the load", lambda c: c["result"].contact_force),
    "load_height": ("m", "resting height of the load's centre", lambda c: c["result"].load_height),
    "settle_time": ("s", "simulated time to rest (None when it did not settle)",
                    lambda c: c["result"].sim_time if c["result"].settled else None),
    "sim_time": ("s", "simulated time run", lambda c: c["result"].sim_time),
    "max_speed": ("m/s", "largest node speed at the end",
                  lambda c: _max_speed(c["state"].node_velocities)),
    "max_link_strain": ("-", "largest |length / rest length - 1| over the links", _max_strain),
    "max_penetration": ("m", "deepest contact penetration (engines that report it)", _penetration),
    "steps_per_second": ("1/s", "engine steps per wall-clock second",
                         lambda c: c["result"].steps_per_second),
    "oracle_d_mean": ("m", "D_mean of the static oracle (Spring Joint scenes)", _oracle_d_mean),
    "oracle_rel_err": ("-", "D_mean / oracle D_mean - 1", _oracle_rel_err),
}  # fmt: skip


def _max_speed(v: np.ndarray) -> float:
    from springmesh import measure

    return measure.max_speed(v)


def versions(engine: str) -> dict[str, str | None]:
    import springmesh
    from springmesh.engines import describe

    return {
        "springmesh_version": springmesh.__version__,
        "engine_version": describe(engine)["package_version"],
        "numpy_version": np.__version__,
        "python_version": platform.python_version(),
    }


def run(inputs: Mapping[str, Any]) -> dict[str, Any]:
    """Run one case; a row: status ("settled", "unsettled", "diverged", "refused"), its
    reason, every measurement asked for (None where it has no value) and the versions."""
    from springmesh.experiment import run_scene
    from springmesh.rest import RestCriterion

    t0 = time.perf_counter()
    engine = inputs["engine"]
    row: dict[str, Any] = {m: None for m in inputs["measure"]}
    row.update(versions(engine["name"]))
    try:
        scene = build_scene(inputs)
        crit = RestCriterion(**inputs["stop"])
        result, sim = run_scene(scene, engine["name"], engine["options"], crit)
    except SimulationError as e:
        return row | {"status": "diverged", "reason": str(e), "case_time": _since(t0)}
    except SpringmeshError as e:  # an engine that cannot realise the scene, ...
        return row | {"status": "refused", "reason": str(e), "case_time": _since(t0)}
    ctx: dict[str, Any] = {"scene": scene, "state": sim.state(), "result": result, "sim": sim}
    for m in inputs["measure"]:
        row[m] = _json_number(MEASUREMENTS[m][2](ctx))
    status = "settled" if result.settled else "unsettled"
    return row | {"status": status, "reason": result.reason, "case_time": _since(t0)}


def _since(t0: float) -> float:
    return time.perf_counter() - t0


def _json_number(v: Any) -> Any:
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    return v
