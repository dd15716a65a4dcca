"""PPO (stable-baselines3) on ClothCornerLift, with its learning curve against the random and
scripted baselines: the curve in docs/envs.md.

Set up once (PyTorch is large, so it is an extra, never a test need):
    UV_PROJECT_ENVIRONMENT=.venv-train .uv/bin/uv sync --locked --extra train
Run:
    .venv-train/bin/python examples/train_ppo.py [--steps 200000] [--envs 8] [--out runs/ppo]

Every --eval-every steps the current policy (deterministic) runs --eval-episodes seeded
episodes; the rows go to OUT/curve.csv as they come (written whole each time, atomically) and
the plot to OUT/curve.png at the end, with the baselines measured on the same seeds.
"""

from __future__ import annotations

import argparse
import csv
import io
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import springmesh.envs  # noqa: F401  (registers the environments)
from springmesh.envs.run import run_episodes
from springmesh.io import atomic_write_text

ENV_ID = "springmesh/ClothCornerLift-v0"
EVAL_SEED = 10_000  # evaluation episodes' seeds: EVAL_SEED, EVAL_SEED + 1, ...


def evaluate(model, episodes: int) -> tuple[float, float]:
    env = gym.make(ENV_ID)
    successes, returns = [], []
    for e in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED + e)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, info = env.step(action)
            total += r
            done = term or trunc
        successes.append(info["is_success"])
        returns.append(total)
    env.close()
    return float(np.mean(successes)), float(np.mean(returns))


def write_csv(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def main() -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--eval-every", type=int, default=20_000)
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("runs/ppo"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    baselines = {
        p: run_episodes(ENV_ID, p, args.eval_episodes, seed=EVAL_SEED)
        for p in ("random", "scripted")
    }
    venv = make_vec_env(ENV_ID, n_envs=args.envs, seed=args.seed)
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, learning_rate=3e-4,
                gamma=0.98, seed=args.seed, verbose=0, device="cpu")  # fmt: skip
    rows: list[dict] = []
    t0 = time.perf_counter()
    done = 0
    while done < args.steps:
        model.learn(args.eval_every, reset_num_timesteps=False)
        done = int(model.num_timesteps)
        success, ret = evaluate(model, args.eval_episodes)
        rows.append({"env_steps": done, "success_rate": success, "mean_return": ret,
                     "wall_s": round(time.perf_counter() - t0, 1)})  # fmt: skip
        write_csv(args.out / "curve.csv", rows)
        print(rows[-1], flush=True)
    plot(rows, baselines, args.out / "curve.png")


def plot(rows: list[dict], baselines: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [r["env_steps"] for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    for ax, key, label in ((axes[0], "success_rate", "success rate"),
                           (axes[1], "mean_return", "mean return")):  # fmt: skip
        ax.plot(x, [r[key] for r in rows], "o-", label="PPO")
        for name, style in (("scripted", "--"), ("random", ":")):
            ax.axhline(baselines[name][key], ls=style, color="k", label=name)
        ax.set_xlabel("env steps")
        ax.set_title(label)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)


if __name__ == "__main__":
    main()
