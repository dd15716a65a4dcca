"""Time each stage of msd's step on one scene, with compiled loops that call it N times over
the step's own arguments (where a step's time goes: docs/msd.md, "Fixed cost").

    .venv/bin/python benchmarks/msd_stages.py --cells 5 --joint spring

The scene is ``springmesh bench --workload grids``'s: C x C cells on 20 x 20 m, Unity's
joints, a 10 kg cube of edge 4 m, after 20 steps (``--paper --warmup 100``: the paper
workload's; ``--cells 20 --size 10 --cube 2 1``: one scene of the batch workload). Pin it
to one core (``taskset -c 0``) to compare runs. The loops compile on the first run (a
minute or two).

``--breakdown`` times the step's own parts where they run, inside a compiled copy of
``step.advance``'s loop (without its kinematic plan), with the processor's cycle counter
around each: the contacts (begin), the step's problem (prepare), the solve, and the
finish; the glue is begin, prepare and finish, the solve is the physics' own work.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from springmesh import engines
from springmesh.engines.msd import solver as sv
from springmesh.engines.msd import step as kernel
from springmesh.material import Material
from springmesh.scene import Box, Scene
from springmesh.topology import grid


@sv.kernel
def _solve(n, args, guess):
    for _ in range(n):
        for j in range(guess.shape[0]):
            args[0][j] = guess[j]
        sv.solve_step(*args)


@sv.kernel
def _evaluate(n, first, a, grad):
    s = 0.0
    for _ in range(n):
        s += sv.evaluate(a[0], a[1], a[4], a[5], a[6], a[7], a[8], a[9], grad, first)
    return s


@sv.kernel
def _hess_mul(n, a, p, out):
    for _ in range(n):
        sv.hess_mul(p, out, a[4], a[5], a[6], a[7], a[8], a[9])


@sv.kernel
def _preconditioner(n, a, whole):
    for _ in range(n):
        sv.preconditioner(a[4][0], a[4][1], a[7], a[8], a[9], a[2], a[12], whole)


@sv.kernel
def _precondition(n, a, r, z):
    b, s = a[12], 0.0
    for _ in range(n):
        s += sv.precondition(r, z, a[4][6].shape[1], a[4][1], b.node_inv, b.body_inv,
                             b.coupled_inv)  # fmt: skip
    return s


@sv.kernel
def _begin(n, model, nodes, bodies, layout, mem, buf):
    c = 0
    for _ in range(n):
        c += kernel._begin(model, nodes, bodies, layout, mem, buf)
    return c


@sv.kernel
def _prepare(n, model, nodes, bodies, layout, mem, counters, buf, count):
    for _ in range(n):
        kernel._prepare(model, nodes, bodies, layout, mem, counters, buf, count)


@intrinsic
def _cycles(typingctx):
    """The processor's cycle counter (llvm.readcyclecounter: rdtsc on x86)."""

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic(
            "llvm.readcyclecounter", fnty=ir.FunctionType(ir.IntType(64), [])
        )
        return builder.call(fn, [])

    return types.uint64(), codegen


def _timed_loop(sources: str):
    """step.advance's loop, timed part by part, cached as advance is: with the digest of the
    sources it inlines among its closure's values (step.sources_digest), so that a cached
    copy never keeps an old solver inside."""

    @sv.njit(cache=True, refcounts=False)
    def advance_timed(steps, model, nodes, bodies, layout, mem, counters, work, stats, totals,
                      buf, cycles):  # fmt: skip
        """step.advance's loop without its plan, the cycles of each part added to
        ``cycles``; returns the steps made (it stops, as advance does, where the contacts
        need more room)."""
        if not sources:
            raise ValueError("no sources")
        for s in range(steps):
            t0 = _cycles()
            count = kernel._begin(model, nodes, bodies, layout, mem, buf)
            if count > mem.found_i.shape[0]:
                return s
            t1 = _cycles()
            kernel._prepare(model, nodes, bodies, layout, mem, counters, buf, count)
            args = kernel._arguments(model, layout, mem, work, stats, buf, count)
            t2 = _cycles()
            sv.solve_step(*args)
            t3 = _cycles()
            kernel._finish(model, nodes, bodies, layout, mem, counters, totals, args, buf)
            t4 = _cycles()
            cycles[0] += t1 - t0
            cycles[1] += t2 - t1
            cycles[2] += t3 - t2
            cycles[3] += t4 - t3
        return steps

    return advance_timed


def breakdown(sim, n: int) -> None:
    """Where a step's time goes inside step(n): begin, prepare, solve, finish."""
    args = sim._kernel_args()
    totals, cycles = args[8], np.zeros(4, np.uint64)
    advance_timed = _timed_loop(kernel.sources_digest())
    advance_timed(0, *args, cycles)  # compiled (or loaded) here, no step made
    t0, before = time.perf_counter(), totals.copy()
    made = advance_timed(n, *args, cycles)
    if made < n:
        raise SystemExit(f"the contacts outgrew their room after {made} steps: fewer --repeats")
    us = (time.perf_counter() - t0) / n * 1e6
    newton, cg = (totals[[kernel.NEWTON, kernel.CG]] - before[[kernel.NEWTON, kernel.CG]]) / n
    print(f"{'step (a copy of advance)':28s} {us:9.2f} us  Newton {newton:.2f}, CG {cg:.1f} a step")
    for name, c in zip(("begin (contacts)", "prepare", "solve", "finish"), cycles, strict=True):
        print(f"  {name:26s} {c / cycles.sum() * us:9.2f} us")
    glue = (cycles[0] + cycles[1] + cycles[3]) / cycles.sum()
    print(f"  {'glue (all but the solve)':26s} {glue * us:9.2f} us ({glue:.0%})")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cells", type=int, default=5)
    p.add_argument("--joint", choices=("spring", "configurable"), default="spring")
    p.add_argument("--repeats", type=int, default=2000)
    p.add_argument("--warmup", type=int, default=20, help="steps before timing (paper: 100)")
    p.add_argument("--size", type=float, default=20.0, help="the mesh's side [m] (batch: 10)")
    p.add_argument("--cube", type=float, nargs=2, default=(4.0, 10.0), metavar=("EDGE", "MASS"),
                   help="the cube's edge [m] and mass [kg] (batch: 2 1)")  # fmt: skip
    p.add_argument(
        "--paper", action="store_true", help="the paper workload's scene (SJ: rotation frozen)"
    )
    p.add_argument("--breakdown", action="store_true", help="begin, prepare, solve and finish "
                   "timed inside the step loop (the glue and the physics)")  # fmt: skip
    a = p.parse_args()
    top = grid((a.cells, a.cells), size=(a.size, a.size))
    extra = {"freeze_rotation": True} if a.paper and a.joint == "spring" else {}
    mat = Material(joint=a.joint, spring_model="unity", **extra)
    scene = Scene(top, mat, (Box(edge=a.cube[0], mass=a.cube[1]),))
    sim = engines.build(scene, "msd")
    sim.step(a.warmup)
    n = a.repeats
    if a.breakdown:  # the same steps as the line below times, in a twin made before them
        twin = engines.build(scene, "msd")
        twin.step(a.warmup)
    d0 = sim.diagnostics.steps, sim.diagnostics.newton_iterations, sim.diagnostics.cg_iterations
    t0 = time.perf_counter()
    sim.step(n)
    d = sim.diagnostics
    print(f"{'step (inside step(n))':28s} {(time.perf_counter() - t0) / n * 1e6:9.2f} us  "
          f"Newton {(d.newton_iterations - d0[1]) / n:.2f}, CG {(d.cg_iterations - d0[2]) / n:.1f}"
          " a step")  # fmt: skip
    if a.breakdown:
        breakdown(twin, n)
        return
    args = sim._step_problem()
    guess = args[0].copy()
    grad, p_, out = np.zeros_like(guess), np.ones_like(guess), np.zeros_like(guess)
    model, nodes, bodies, layout, mem, counters, _, _, _, buf = sim._kernel_args()
    count = len(args[8][0])

    def timed(name, f, *rest):
        f(1, *rest)
        best = min(_once(f, n, rest) for _ in range(3))
        print(f"{name:28s} {best * 1e6:9.2f} us")

    timed("begin (contacts)", _begin, model, nodes, bodies, layout, mem, buf)
    timed("prepare (the step's problem)", _prepare, model, nodes, bodies, layout, mem,
          counters, buf, count)  # fmt: skip
    timed("solve (this step's)", _solve, args, guess)
    print(f"{'':28s} Newton {args[11][0]:.0f}, CG {args[11][1]:.0f}")
    timed("evaluate with blocks", _evaluate, True, args, grad)
    timed("evaluate", _evaluate, False, args, grad)
    timed("Hessian product", _hess_mul, args, p_, out)
    timed("preconditioner set-up", _preconditioner, args, True)
    timed("  at the contacts' nodes", _preconditioner, args, False)
    timed("precondition", _precondition, args, p_, out)


def _once(f, n, rest) -> float:
    t0 = time.perf_counter()
    f(n, *rest)
    return (time.perf_counter() - t0) / n


if __name__ == "__main__":
    main()
