"""The scripted grasp for every gripper on every engine with kinematic bodies, as the Markdown
table in docs/grippers.md: what `springmesh grasp --gripper NAME --engine E --json` reports
(the default cloth, 20 N grip force, 0.1 m lift). On an engine that simulates a model whole
(mujoco) a gripper with a model runs twice: its pads as kinematic boxes (``--pad-boxes``, as on
every engine) and the whole model on its joints (``--whole-model``, mujoco's default).

    .venv/bin/python benchmarks/grasp_table.py [--engine msd ...] [--grip-force 20]
"""

from __future__ import annotations

import argparse
import time

from springmesh import engines
from springmesh.gripper import GRIPPERS, cloth_scene, preset, start_grasp


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--engine", action="append", help="engines (default: all with kinematic bodies)"
    )
    ap.add_argument("--gripper", action="append", help="grippers (default: all)")
    ap.add_argument("--grip-force", type=float, default=None, help="[N] (default: each one's)")
    args = ap.parse_args()
    names = args.engine or [
        e for e in engines.ENGINES
        if engines.available(e) and "kinematic-bodies" in engines.engine_module(e).CAPABILITIES
    ]  # fmt: skip
    print(
        "| gripper | engine | fingers | lift / commanded | slip [mm] | peak force [N] | grip "
        "force held [N] (commanded) | wall [s] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for gripper in args.gripper or GRIPPERS:
        spec = preset(gripper)
        for engine in names:
            whole = spec.articulation is not None and "kinematic-models" in (
                engines.engine_module(engine).CAPABILITIES
            )
            for model in (False, True) if whole else (False,):
                t = time.perf_counter()
                run = start_grasp(
                    spec, 0.10, engine=engine, scene=cloth_scene(), grip_force=args.grip_force,
                    whole_model=model,
                )  # fmt: skip
                r = run.run()
                print(
                    f"| {gripper} | {engine} | {run.fingers} | "
                    f"{r.lift_achieved / r.lift_commanded:.3f} | {r.slip * 1000:.2f} | "
                    f"{r.peak_contact_force:.1f} | {r.hold_grip_force:.2f} ({r.grip_force:g}"
                    f"{'' if r.grip_force_reached else ', not reached'}) | "
                    f"{time.perf_counter() - t:.1f} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
