"""A frame of each task environment under its scripted policy: docs/img/env_*.png.

Run: .venv/bin/python examples/env_frames.py [--out docs/img]
Each frame is the episode's last (CornerLift and PadPress: when they succeed); ClothFlatten
also gives its first (the crumpled cloth).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from springmesh.envs import ENV_IDS, make_env
from springmesh.envs.policies import make_policy
from springmesh.viewer.render import write_png


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="docs/img")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    out = Path(args.out)
    for env_id in ENV_IDS:
        name = env_id.split("/")[1].split("-")[0]
        env = make_env(env_id, render_mode="rgb_array", width=480, height=360)
        env.reset(seed=args.seed)
        if name == "ClothFlatten":
            write_png(out / f"env_{name}_start.png", env.render())
        policy = make_policy("scripted", env)
        done = False
        while not done:
            _, _, term, trunc, info = env.step(policy(env))
            done = term or trunc
        path = write_png(out / f"env_{name}.png", env.render())
        print(f"{path}: success {info['is_success']}, metric {info['metric']:.4g}")


if __name__ == "__main__":
    main()
