"""The engines timed on the same named workloads, in one process, one after another.

Machines are noisy (speed swings of 2x between runs are common here): a result is each
engine's steps/s and its ratio to the first engine *of the same run*, which is what to
compare. ``springmesh bench`` and ``benchmarks/bench_engines.py`` both run these.

Workloads (each times ``steps`` steps after a warm-up):

- ``paper``: the paper's workload, 50 x 50 cells on 20 x 20 m, k = 10, c = 1, 0.01 kg nodes,
  radius = spacing, a 10 kg cube of edge 4 m, dt = 0.01 s: Spring Joints (Unity's, rotation
  frozen as in the SJ bed) and Configurable Joints, after 100 steps (the cube has landed).
- ``fig4``: the Fig. 4 cloth, 10 x 10 cells on 5 m held along one edge, k = 1000, c = 100,
  under gravity, from rest; with the tip's sag (whether the engine held the stiff cloth).
- ``grids``: C x C cells on 20 x 20 m, Unity's Spring and Configurable Joints, with a 10 kg
  cube of edge 4 m, after 20 warm-up steps in which the cube lands; with the build time.
- ``scale``: C x C cells (1000: about a million nodes), axial springs, no load, gravity on
  the nodes; build time, and the process's peak memory per link.
- ``batch``: N independent scenes of 20 x 20 cells (Unity's Spring Joints, a 1 kg cube of
  edge 2 m on 10 x 10 m) stepped together (``springmesh.batch.Batch``) on 1 and 2 cores, N =
  1, 16 and 256 (``cells``: other N); aggregate node-steps/s, the figure learning users
  batch for. Pinned to the cores it names, whatever ``--all-cores`` says.
- ``env``: ClothCornerLift's native vector env (springmesh.envs, its default 10 x 10 cloth
  and 5 physics steps an env step) with N = 1, 16 and 256 scenes on 1 and 2 cores, random
  actions; aggregate env-steps/s ("steps/s") and node-steps/s. Pinned as ``batch``.

An engine may be timed in several variants (``variants``: name and options), PhysX's
``spring_joint=d6`` beside its default for instance.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from springmesh import engines
from springmesh.errors import ParameterError, check_choice, check_int
from springmesh.material import Material
from springmesh.scene import Box, Scene
from springmesh.topology import grid

WORKLOADS = ("paper", "fig4", "grids", "scale", "batch", "env")
DEFAULT_CELLS = {"grids": (10, 20, 50), "scale": (100,), "batch": (1, 16, 256), "env": (1, 16, 256)}


def _timed(sim: engines.Simulation, warmup: int, steps: int) -> float:
    sim.step(warmup)
    t0 = time.perf_counter()
    sim.step(steps)
    sim.state()
    return steps / (time.perf_counter() - t0)


def paper(joint: str, steps: int, engine: str, options: Mapping[str, Any]) -> dict[str, Any]:
    top = grid((50, 50), size=(20, 20))
    extra = {"freeze_rotation": True} if joint == "spring" else {}
    mat = Material(joint=joint, spring_model="unity", **extra)
    sim = engines.build(Scene(top, mat, (Box(edge=4, mass=10),)), engine, options)
    return {"steps/s": _timed(sim, 100, steps)}


def fig4(joint: str, steps: int, engine: str, options: Mapping[str, Any]) -> dict[str, Any]:
    top = grid((10, 10), size=(5, 5))
    mat = Material(joint=joint, k=1000.0, c=100.0, fixed="edge-xmin", node_gravity=True)
    sim = engines.build(Scene(top, mat), engine, options)
    sps = _timed(sim, 1, steps)  # after one step: a process's first loads the kernels
    pos = sim.state().node_positions
    tip = np.isclose(top.positions[:, 0], top.positions[:, 0].max())
    sag = float(-(pos[tip, 2] - top.positions[tip, 2]).mean())
    return {"steps/s": sps, "tip sag [m]": sag}


def grids(
    cells: int, joint: str, steps: int, engine: str, options: Mapping[str, Any]
) -> dict[str, Any]:
    top = grid((cells, cells), size=(20, 20))
    mat = Material(joint=joint, spring_model="unity")
    t0 = time.perf_counter()
    sim = engines.build(Scene(top, mat, (Box(edge=4, mass=10),)), engine, options)
    build_s = time.perf_counter() - t0
    return {"steps/s": _timed(sim, 20, steps), "build [s]": build_s}


def scale(cells: int, steps: int, engine: str, options: Mapping[str, Any]) -> dict[str, Any]:
    import resource

    top = grid((cells, cells), size=(cells, cells))
    mat = Material(spring_model="axial", node_gravity=True)
    t0 = time.perf_counter()
    sim = engines.build(Scene(top, mat), engine, options)
    sim.step(1)
    build_s = time.perf_counter() - t0
    sps = _timed(sim, 0, steps)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    return {
        "nodes": top.n_nodes, "links": top.n_links, "build+1 step [s]": build_s,
        "steps/s": sps, "peak bytes/link": peak / top.n_links,
    }  # fmt: skip


def batch(
    scenes: int, cores: int, steps: int, engine: str, options: Mapping[str, Any]
) -> dict[str, Any]:
    from springmesh.batch import Batch

    top = grid((20, 20), size=(10, 10))
    mat = Material(joint="spring", spring_model="unity")
    scene = Scene(top, mat, (Box(edge=2, mass=1),))
    with _on_cores(cores), Batch([scene] * scenes, engine, options, workers=cores) as b:
        b.step(20)  # the cube lands
        t0 = time.perf_counter()
        b.step(steps)
        wall = time.perf_counter() - t0
    node_steps = scenes * top.n_nodes * steps / wall
    return {"steps/s": scenes * steps / wall, "node-steps/s": node_steps}


def env(
    scenes: int, cores: int, steps: int, engine: str, options: Mapping[str, Any]
) -> dict[str, Any]:
    from springmesh.envs import make_vector_env

    with _on_cores(cores):
        vec = make_vector_env("springmesh/ClothCornerLift-v0", scenes, workers=cores,
                              engine=engine, engine_options=dict(options))  # fmt: skip
        try:
            vec.reset(seed=0)
            rng = np.random.default_rng(0)
            actions = rng.uniform(-1, 1, (steps, *vec.action_space.shape))
            vec.step(actions[0])  # warm: the first step's one-off costs
            t0 = time.perf_counter()
            for a in actions:
                vec.step(a)
            wall = time.perf_counter() - t0
            repeat = vec.envs[0].config.action_repeat
            nodes = vec.envs[0].topology.n_nodes
        finally:
            vec.close()
    rate = scenes * steps / wall
    return {"steps/s": rate, "physics steps per env step": repeat,
            "node-steps/s": rate * repeat * nodes}  # fmt: skip


@contextlib.contextmanager
def _on_cores(cores: int) -> Iterator[None]:
    """This process pinned to its first ``cores`` CPUs for the block. Affinity is a thread's
    own and inherited: enter before a batch or vector env makes its threads."""
    allowed = _cpus() if hasattr(os, "sched_setaffinity") else []
    if allowed:
        os.sched_setaffinity(0, set(allowed[:cores]))
    try:
        yield
    finally:
        if allowed:
            os.sched_setaffinity(0, set(allowed))


def _cpus() -> list[int]:
    return sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else [0]


def one_core() -> int | None:
    """Pin this process to one CPU (engines compared on one core); the CPU, or None where
    the platform cannot."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return cpu


def run(
    workload: str = "paper",
    engine_names: Sequence[str] | None = None,
    steps: int = 100,
    cells: Sequence[int] | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
    variants: Sequence[tuple[str, Mapping[str, Any]]] | None = None,
) -> list[dict[str, Any]]:
    """Time ``workload`` on each engine in turn; one row per case and engine, with the
    ratio of its steps/s to the first engine's on the same case. Engines whose package is
    missing are left out (named in a row's ``note``). ``variants`` (name, options) time an
    engine in several settings instead of ``engine_names``; ``options`` (per engine name)
    go to every variant of that engine, under the variant's own."""
    check_choice("workload", workload, WORKLOADS)
    check_int("steps", steps, 1)
    if variants is None:
        names = list(engines.ENGINES if engine_names is None else engine_names)
        variants = [(e, {}) for e in names]
    if not variants:
        raise ParameterError("engines", [], "must name at least one engine")
    for name, _ in variants:
        check_choice("engine", name, engines.ENGINES)
    runs = []
    for name, own in variants:
        opts = engines.make_options(name, {**(options or {}).get(name, {}), **own}).to_dict()
        label = name + "".join(f":{k}={v}" for k, v in own.items())
        runs.append((label, name, opts))
    for e in options or {}:
        if e not in {name for name, _ in variants}:
            raise ParameterError("engine option", e, "names an engine that is not benchmarked")
    sizes = list(cells or DEFAULT_CELLS.get(workload, ()))
    for c in sizes:
        check_int("cells", c, 1)
    if workload in ("paper", "fig4"):
        cases = [(f"{workload} {j}", (j,)) for j in ("spring", "configurable")]
        fn = paper if workload == "paper" else fig4
    elif workload == "grids":
        cases = [(f"{c}x{c} {j}", (c, j)) for c in sizes for j in ("spring", "configurable")]
        fn = grids
    elif workload in ("batch", "env"):
        cores = [c for c in (1, 2) if c <= len(_cpus())]
        cases = [
            (f"{n} scene{'s' * (n != 1)}, {c} core{'s' * (c > 1)}", (n, c))
            for n in sizes
            for c in cores
        ]
        fn = batch if workload == "batch" else env
    else:
        cases = [(f"{c}x{c}", (c,)) for c in sizes]
        fn = scale
    rows = []
    for label, args in cases:
        base = None
        for tag, e, opts in runs:
            if not engines.available(e):
                row = {"case": label, "engine": tag, "note": "package not installed"}
            else:
                r = fn(*args, steps, e, opts)
                base = base or r["steps/s"]
                row = {"case": label, "engine": tag, **r, "ratio": round(r["steps/s"] / base, 3)}
            rows.append(row)
            if on_row is not None:
                on_row(row)
    return rows
