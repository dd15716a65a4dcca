"""The paper's other claims, as measured experiments (Fig. 3, Fig. 4, section 5, the law)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from springmesh.engines import DEFAULT_ENGINE, make_options
from springmesh.errors import SimulationError


def engine_label(engine: str, options: Mapping[str, Any]) -> str:
    """How reports name an engine run: "physx (profile=unity)"."""
    opts = ", ".join(f"{k}={v}" for k, v in options.items())
    return f"{engine} ({opts})" if opts else engine


def fig4_sheet(
    duration: float = 4.0,
    cells: int = 10,
    size: float = 5.0,
    runs: Sequence[tuple[str, Mapping[str, Any]]] = ((DEFAULT_ENGINE, {}),),
) -> dict[str, Any]:
    """A sheet held along one edge under gravity: tip sag over time, Spring vs Configurable,
    for each (engine, options) of ``runs``. The original's cloth scene values: k = 1000 N/m,
    c = 100 N s/m, node mass 0.01 kg."""
    import springmesh as sm
    from springmesh.engines import build
    from springmesh.scene import Scene

    top = sm.grid((cells, cells), size=(size, size))
    tip = np.isclose(top.positions[:, 0], top.positions[:, 0].max())
    out: dict[str, Any] = {"cells": cells, "size": size, "k": 1000.0, "c": 100.0, "runs": []}
    for engine, options in runs:
        run: dict[str, Any] = {}
        for joint in ("spring", "configurable"):
            mat = sm.Material(joint=joint, k=1000.0, c=100.0, fixed="edge-xmin", node_gravity=True)
            sim = build(Scene(top, mat), engine, options)
            t, sag = [0.0], [0.0]
            while sim.time < duration - 1e-9:
                sim.step(5)
                t.append(sim.time)
                z = sim.state().node_positions[tip, 2]
                sag.append(float(-(z - top.positions[tip, 2]).mean()))
            run[joint] = {"t": t, "tip_sag": sag, "final": float(np.mean(sag[-2:]))}
        opts = sim.options.to_dict()
        label = engine_label(engine, opts)
        out["runs"].append({"label": label, "engine": engine, "options": opts, **run})
    return out


def fig3_penetration(
    cells: int = 8,
    layers: int = 3,
    mass: float = 5.0,
    engine: str = DEFAULT_ENGINE,
    options: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """A cube pressed into a multilayer pad: colliders on every layer against the top only."""
    import springmesh as sm
    from springmesh.experiment import run_scene
    from springmesh.rest import RestCriterion
    from springmesh.scene import Box, Scene

    top = sm.multilayer((cells, cells), size=(cells, cells), layers=layers, separation=0.5)
    out: dict[str, Any] = {"cells": cells, "layers": layers, "mass": mass}
    for colliders in ("all", "top"):
        mat = sm.Material(
            joint="configurable",
            colliders=colliders,
            collider_radius=0.3,
            freeze_bottom_layer=True,
        )
        scene = Scene(top, mat, (Box(edge=1.0, mass=mass),))
        try:
            res, sim = run_scene(scene, engine, options, RestCriterion(max_time=20))
        except SimulationError as e:  # the report says so; the other runs go on
            out[colliders] = {"settled": False, "reason": str(e), "penetration": None}
            continue
        start = scene.object_position(0)[2]
        out[colliders] = {
            "settled": res.settled,
            "reason": res.reason,
            "penetration": float(start - sim.state().object_poses[0, 2]),
            "d_mean": res.d_mean,
        }
    out.update(engine=engine, options=make_options(engine, options).to_dict())
    return out


def fig3_shear(
    cells: int = 8,
    layers: int = 3,
    force: float = 0.05,
    engine: str = DEFAULT_ENGINE,
    options: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """A lateral force on every top-layer node of a pad with a frozen bottom layer: the
    mean shear displacement of the top layer, with only vertical inter-layer links against
    vertical + 4 diagonals (the paper's 5-connectivity)."""
    import springmesh as sm
    from springmesh.engines import build
    from springmesh.rest import RestCriterion, run_until_rest
    from springmesh.scene import Scene

    out: dict[str, Any] = {"cells": cells, "layers": layers, "force_per_node": force}
    for mode in ("vertical", "vertical+4"):
        top = sm.multilayer((cells, cells), size=(cells, cells), layers=layers, interlayer=mode)
        mat = sm.Material(
            joint="spring", spring_model="axial", fixed="none", freeze_bottom_layer=True, c=2.0
        )
        sim = build(Scene(top, mat), engine, options)
        f = np.zeros((top.n_nodes, 3))
        f[top.layer == 0, 0] = force
        sim.set_node_forces(f)
        try:
            run = run_until_rest(sim, RestCriterion(max_time=30))
        except SimulationError as e:  # the report says so; the other runs go on
            out[mode] = {"settled": False, "reason": str(e), "shear": None}
            continue
        top_layer = top.layer == 0
        dx = sim.state().node_positions[top_layer, 0] - top.positions[top_layer, 0]
        out[mode] = {"settled": run.settled, "reason": run.reason, "shear": float(dx.mean())}
    out.update(engine=engine, options=make_options(engine, options).to_dict())
    return out


def load_law(rows: Sequence[dict[str, Any]], value: str = "d_mean") -> list[dict[str, Any]]:
    """Fit D_mean = a F^b over the cube masses, per joint set-up, resolution and edge."""
    groups: dict[tuple, list[tuple[float, float]]] = {}
    for r in rows:
        v = r.get(value)
        if v is None or not (isinstance(v, float) and math.isfinite(v)) or v <= 0:
            continue
        if r.get("scale", 1.0) != 1.0:
            continue
        groups.setdefault((r["joint"], r["cells"], r["cube_edge"]), []).append(
            (r["cube_mass"] * 9.81, v)
        )
    fits = []
    for (joint, cells, edge), pts in sorted(groups.items()):
        if len({f for f, _ in pts}) < 2:
            continue
        f, d = np.array(pts).T
        b, log_a = np.polyfit(np.log(f), np.log(d), 1)
        fits.append(
            dict(
                joint=joint,
                cells=cells,
                cube_edge=edge,
                a=float(np.exp(log_a)),
                b=float(b),
                loads=len(pts),
            )
        )
    return fits
