"""The paper's experiment protocol (section 4.1): cases, one case run, many cases in parallel.

Each finished case is written atomically to ``<out>/cases/<id>.json``; a rerun skips cases
whose file is there with the same inputs, so a killed run resumes where it stopped.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from springmesh import cases
from springmesh.engines import DEFAULT_ENGINE, make_options
from springmesh.errors import ParameterError, check_choice, check_positive
from springmesh.io import atomic_write_text
from springmesh.reproduce import paper

# The three Spring/Configurable Joint set-ups. "sj-unity" is the original's SJ bed (Unity's
# coincident-anchor Spring Joint, interior rotation frozen), what the paper's Unity runs used;
# "sj-axial" is the axial spring the paper's text describes; "cj" the Configurable Joint scene.
JOINTS: dict[str, dict[str, Any]] = {
    "sj-unity": dict(joint="spring", spring_model="unity", freeze_rotation=True),
    "sj-axial": dict(joint="spring", spring_model="axial", freeze_rotation=True),
    "cj": dict(joint="configurable"),
}
# The oracle of each set-up: its link model, and the load guided (centred, upright; a free
# frictionless cube slides off a turning CJ mesh, where the protocol's friction holds it).
ORACLE_MODEL = {"sj-unity": "unity", "sj-axial": "axial", "cj": "configurable"}
PROTOCOL_VERSION = 3  # 2: cases name their engine and its options; 3: CJ cases their oracle


@dataclasses.dataclass(frozen=True, order=True)
class Case:
    joint: str
    cells: int
    cube_mass: float
    cube_edge: float
    scale: float = 1.0  # geometry and load scale (section 5: 1, 0.1, 0.01)
    engine: str = DEFAULT_ENGINE
    # The engine's options as sorted (key, value) pairs, every option spelled out (hashable,
    # and equal for equal options however they were given); () on input: the defaults.
    options: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        check_choice("joint", self.joint, tuple(JOINTS))
        opts = make_options(self.engine, dict(self.options)).to_dict()
        object.__setattr__(self, "options", tuple(sorted(opts.items())))
        if int(self.cells) < 1:
            raise ParameterError("cells", self.cells, "must be >= 1")
        check_positive("cube_mass", self.cube_mass)
        check_positive("cube_edge", self.cube_edge)
        check_positive("scale", self.scale)

    @property
    def id(self) -> str:
        s = f"{self.joint}_c{self.cells}_m{self.cube_mass:g}_e{self.cube_edge:g}"
        if self.scale != 1.0:
            s += f"_s{self.scale:g}"
        return s + "_" + run_tag(self.engine, self.engine_options)

    @property
    def engine_options(self) -> dict[str, Any]:
        return dict(self.options)

    def inputs(self) -> dict[str, Any]:
        """The case's inputs as JSON values, every engine option spelled out."""
        d = dataclasses.asdict(self)
        del d["options"]
        d["engine_options"] = self.engine_options
        d["protocol_version"] = PROTOCOL_VERSION
        return d

    def stored(self) -> cases.Case:
        """The case as the store keeps it (file: its id; reused with the same inputs and
        protocol version)."""
        return cases.Case("reproduce", self.inputs(), PROTOCOL_VERSION, name=self.id)


def run_tag(engine: str, options: Mapping[str, Any]) -> str:
    """The engine and its options' values in a file name: ``physx-unity-distance``."""
    return "-".join([engine, *map(str, options.values())])


def paper_cases(
    joints: Iterable[str] = tuple(JOINTS), engine: str = DEFAULT_ENGINE, options: Any = ()
) -> list[Case]:
    """Every case of the paper's section 4: resolutions x masses x edges, per joint set-up."""
    return [
        Case(j, c, m, e, engine=engine, options=options)
        for j in joints
        for c in paper.RESOLUTIONS
        for m in paper.CUBE_MASSES
        for e in paper.CUBE_EDGES
    ]


def quick_cases(engine: str = DEFAULT_ENGINE, options: Any = ()) -> list[Case]:
    """A selection that finishes in minutes: 10 kg over every edge at 5, 10 and 20 cells
    (Tables 2 and 4), and 1 and 5 kg with the 4 m cube at 10 and 20 cells (Tables 3 and 5)."""
    out = []
    for j in JOINTS:
        grid = [(c, 10.0, e) for c in (5, 10, 20) for e in paper.CUBE_EDGES]
        grid += [(c, m, 4.0) for c in (10, 20) for m in (1.0, 5.0)]
        out += [Case(j, c, m, e, engine=engine, options=options) for c, m, e in grid]
    return out


def build_scene(case: Case):
    import springmesh as sm
    from springmesh.scene import Box, Scene

    size = paper.MESH_SIZE * case.scale
    top = sm.grid((case.cells, case.cells), size=(size, size))
    mat = sm.Material(k=paper.K, c=paper.K / 10, **JOINTS[case.joint])
    cube = Box(edge=case.cube_edge * case.scale, mass=case.cube_mass * case.scale)
    return Scene(top, mat, (cube,))


ORACLE_VERSION = 1


def oracle_case(case: Case) -> cases.Case:
    """The oracle of ``case``'s scene: one for all the engine variants that run it, kept in
    ``out/oracles`` (the CJ's at 50 cells takes about a minute)."""
    inputs: dict[str, Any] = {k: getattr(case, k) for k in CASE_KEY}
    inputs.update(model=ORACLE_MODEL[case.joint], load="guided")
    name = case.id.rsplit("_", 1)[0]  # the case's id without its engine
    return cases.Case("oracle", inputs, ORACLE_VERSION, name=name)


def run_oracle(inputs: dict[str, Any]) -> dict[str, Any]:
    """The oracle of one scene of the protocol: D_mean, K_eq and the centre-line profile."""
    from springmesh import measure, oracle
    from springmesh.errors import SimulationError

    scene = build_scene(Case(*(inputs[k] for k in CASE_KEY)))
    try:
        o = oracle.solve(scene, spring_model=inputs["model"], load=inputs["load"])
    except SimulationError as e:  # kept: it would fail the same way again
        return {"d_mean": None, "k_eq": None, "profile_w": [], "failed": str(e)}
    _, w = measure.centre_line_profile(scene.topology.positions, o.positions)
    return {"d_mean": o.d_mean, "k_eq": o.k_eq, "profile_w": w.tolist()}


def run_case(
    case: Case, max_time: float = 60.0, oracle_result: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Run one case in its engine, beside its oracle (``oracle_result``: the one its scene's
    oracle case stored; None: solved here); a JSON record."""
    from springmesh import measure
    from springmesh.errors import SimulationError
    from springmesh.experiment import run_scene
    from springmesh.rest import RestCriterion

    scene = build_scene(case)
    top = scene.topology
    try:
        result, sim = run_scene(
            scene, case.engine, case.engine_options, RestCriterion(max_time=max_time)
        )
    except SimulationError as e:  # recorded, not fatal: the other cases still run
        return failed_row(case, str(e)) | dict(
            nodes=top.n_nodes, links=top.n_links, spacing=top.spacing
        )
    pos = sim.state().node_positions
    ok = result.settled
    x, w = measure.centre_line_profile(top.positions, pos)
    row: dict[str, Any] = case.inputs()
    row.update(
        id=case.id,
        nodes=top.n_nodes,
        links=top.n_links,
        spacing=top.spacing,
        d_mean=result.d_mean if ok else None,
        k_eq=result.k_eq if ok and math.isfinite(result.k_eq) else None,
        d_mean_at_stop=result.d_mean,
        settled=ok,
        reason=result.reason,
        sim_time=result.sim_time,
        wall_time=result.wall_time,
        build_time=result.build_time,
        steps_per_second=result.steps_per_second,
        load_height=result.load_height,
        contact_force=result.contact_force,
        max_deflection=result.max_deflection,
        profile_x=x.tolist(),
        profile_w=w.tolist(),
    )
    if case.joint in ORACLE_MODEL:
        o = oracle_result or run_oracle(oracle_case(case).inputs)
        row.update(
            oracle_d_mean=o["d_mean"],
            oracle_k_eq=o["k_eq"],
            oracle_rel_err=(
                result.d_mean / o["d_mean"] - 1.0 if ok and (o["d_mean"] or 0) > 0 else None
            ),
            oracle_profile_w=o["profile_w"],
        )
    else:
        row.update(oracle_d_mean=None, oracle_k_eq=None, oracle_rel_err=None)
    return row


CASE_KEY = ("joint", "cells", "cube_mass", "cube_edge", "scale")


def other_engine_records(out: Path, rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The records in ``out/cases`` of the same cases as ``rows`` run by other engines (or
    other options): what the report sets side by side."""
    mine = {(r.get("engine"), json.dumps(r.get("engine_options"), sort_keys=True)) for r in rows}
    wanted = {tuple(r.get(k) for k in CASE_KEY) for r in rows}
    found = []
    for record in cases.Store(out).records("reproduce"):
        r = record["result"]
        run = (r.get("engine"), json.dumps(r.get("engine_options"), sort_keys=True))
        if run not in mine and tuple(r.get(k) for k in CASE_KEY) in wanted:
            found.append(r)
    return found


def load_done(case: Case, out: Path) -> dict[str, Any] | None:
    """The stored record of ``case``, if there is one with the same inputs (cases.Store)."""
    return cases.Store(out).get(case.stored())


def failed_row(case: Case, reason: str) -> dict[str, Any]:
    """The record of a case that did not run to a result (it diverged, or its worker
    raised): no measurements, its reason."""
    row = case.inputs()
    row.update(
        id=case.id, d_mean=None, k_eq=None, settled=False, reason=reason, profile_x=[],
        profile_w=[], oracle_d_mean=None, oracle_k_eq=None, oracle_rel_err=None,
    )  # fmt: skip
    return row


def _run_one(job: tuple[Case, float, dict[str, Any] | None]) -> dict[str, Any]:
    return run_case(*job)


def run_cases(
    todo_cases: Sequence[Case],
    out: str | os.PathLike,
    workers: int = 2,
    max_time: float = 60.0,
    progress: bool = True,
    on_done: Callable[[dict[str, Any]], None] | None = None,
    backend: str = "local",
    address: str | None = None,
) -> list[dict[str, Any]]:
    """Every case's record: those stored in ``out/cases`` reused, the others run on
    ``backend`` (local processes or Ray; ``cases.run``), the driver storing each as it
    arrives. A case whose worker raised is recorded in the result, not stored, so that a
    rerun tries it again."""
    store = cases.Store(out).prepare()
    stored = {c.id: c.stored() for c in todo_cases}
    by_key = {stored[c.id].key: c for c in todo_cases}
    # The oracles first, one per scene whatever the variants, for the cases still to run.
    needed = {
        o.key: o for c in todo_cases
        if c.joint in ORACLE_MODEL and store.get(stored[c.id]) is None
        for o in (oracle_case(c),)
    }  # fmt: skip
    oracles = cases.run(
        sorted(needed.values(), key=lambda o: -o.inputs["cells"]), run_oracle,
        cases.Store(out, "oracles").prepare(), backend=backend, workers=workers,
        address=address,
    )  # fmt: skip
    # Big meshes first, so that the pool does not end waiting on one long case.
    order = sorted(todo_cases, key=lambda c: (-c.cells, c.joint != "cj", c.id))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo_cases), unit="case", desc="reproduce")

    def done(case: cases.Case, row: dict[str, Any], reused: bool) -> None:
        if bar:
            bar.update()
        if on_done:
            on_done(row)

    def error(case: cases.Case, reason: str) -> dict[str, Any]:  # not stored: rerun next time
        return failed_row(by_key[case.key], f"failed: {reason}")

    try:
        rows = cases.run(
            [stored[c.id] for c in order], _run_one, store,
            payload=lambda c: (by_key[c.key], max_time, _oracle_of(by_key[c.key], oracles)),
            keep=lambda row: True,
            on_done=done, on_error=error, backend=backend, workers=workers, address=address,
        )  # fmt: skip
    finally:
        if bar:
            bar.close()
    return [rows[stored[c.id].key] for c in todo_cases]


def _oracle_of(case: Case, oracles: dict[str, Any]) -> dict[str, Any] | None:
    return oracles.get(oracle_case(case).key) if case.joint in ORACLE_MODEL else None


CSV_COLUMNS = (
    "id", "joint", "cells", "cube_mass", "cube_edge", "scale", "engine", "engine_options",
    "nodes", "links",
    "spacing", "d_mean", "k_eq", "settled", "reason", "sim_time", "wall_time", "build_time",
    "steps_per_second", "load_height", "contact_force", "max_deflection", "d_mean_at_stop",
    "oracle_d_mean", "oracle_k_eq", "oracle_rel_err",
)  # fmt: skip


def write_csv(rows: Sequence[dict[str, Any]], path: str | os.PathLike) -> None:
    import csv
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: _csv_value(r.get(k)) for k in CSV_COLUMNS})
    atomic_write_text(path, buf.getvalue())


def _csv_value(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, dict):  # engine options: one cell, key=value pairs
        return " ".join(f"{k}={x}" for k, x in v.items())
    return v


def mean_or_none(values: Iterable[float | None]) -> float | None:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.mean(v)) if v else None
