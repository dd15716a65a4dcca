"""Episodes of a policy on a task, summarised: what ``springmesh env run`` prints.

With ``num_envs`` > 1 the episodes run in the native vector env (its NEXT_STEP autoreset),
each scene with its own policy; the first ``episodes`` to finish are counted.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from springmesh.envs.policies import make_policy
from springmesh.errors import check_int


def run_episodes(
    env_id: str,
    policy: str = "scripted",
    episodes: int = 10,
    num_envs: int = 1,
    seed: int = 0,
    video: str | os.PathLike | None = None,
    workers: int | None = None,
    settings: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Run ``episodes`` episodes; the success rate, the mean final metric and return, and the
    env steps per second of wall time (resets included)."""
    from springmesh.envs import make_env, make_vector_env, resolve_id

    env_id = resolve_id(env_id)
    episodes = check_int("episodes", episodes, 1)
    num_envs = check_int("num_envs", num_envs, 1)
    seed = check_int("seed", seed, 0)  # Gymnasium's seeds are non-negative
    kwargs = dict(settings or {})
    if video is not None:
        kwargs["render_mode"] = "rgb_array"
    writer = None
    records: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    steps = 0
    if num_envs == 1:
        env = make_env(env_id, **kwargs)
    else:
        vec = make_vector_env(env_id, num_envs, workers=workers, **kwargs)
    try:
        if video is not None:
            from springmesh.viewer.render import VideoWriter

            fps = (env if num_envs == 1 else vec).metadata["render_fps"]
            writer = VideoWriter(Path(video), fps)
        if num_envs == 1:
            for e in range(episodes):
                env.reset(seed=seed + e)
                pol = make_policy(policy, env, seed + e)
                total, done = 0.0, False
                while not done:
                    if writer is not None:
                        writer.add(env.render())
                    _, r, term, trunc, info = env.step(pol(env))
                    total += r
                    steps += 1
                    done = term or trunc
                records.append(_record(info, total, env.steps))
            env.close()
        else:
            steps = _run_vector(vec, policy, episodes, seed, writer, records)
        wall = time.perf_counter() - t0
    except BaseException:
        if writer is not None:
            writer.abort()
        (env if num_envs == 1 else vec).close()
        raise
    if writer is not None:
        writer.close()
    return {
        "env_id": env_id,
        "policy": policy,
        "episodes": len(records),
        "num_envs": num_envs,
        "success_rate": float(np.mean([r["is_success"] for r in records])),
        "mean_metric": float(np.mean([r["metric"] for r in records])),
        "mean_return": float(np.mean([r["return"] for r in records])),
        "env_steps": steps,
        "env_steps_per_second": steps / wall,
        "wall_time": wall,
        "video": str(video) if video is not None else None,
        "runs": records,
    }


def _record(info: Mapping[str, Any], total: float, length: int) -> dict[str, Any]:
    return {"is_success": bool(info["is_success"]), "metric": float(info["metric"]),
            "return": float(total), "length": int(length)}  # fmt: skip


def _run_vector(vec, policy, episodes, seed, writer, records) -> int:
    obs, _ = vec.reset(seed=seed)
    envs = vec.envs
    policies = [make_policy(policy, e, seed + i) for i, e in enumerate(envs)]
    returns = np.zeros(vec.num_envs)
    lengths = np.zeros(vec.num_envs, int)
    restarted = np.zeros(vec.num_envs, bool)
    steps = 0
    try:
        while len(records) < episodes:
            if writer is not None:
                writer.add(envs[0].render())
            actions = np.stack([
                np.zeros(vec.single_action_space.shape) if restarted[i] else policies[i](e)
                for i, e in enumerate(envs)
            ])  # fmt: skip
            _, rewards, terms, truncs, infos = vec.step(actions)
            for i in np.flatnonzero(restarted):  # reset in this step (NEXT_STEP autoreset)
                policies[i] = make_policy(policy, envs[i], seed + vec.num_envs + steps + i)
            returns += np.where(restarted, 0.0, rewards)
            lengths += ~restarted
            steps += int((~restarted).sum())
            done = terms | truncs
            for i in np.flatnonzero(done):
                if len(records) < episodes:
                    info = {k: infos[k][i] for k in ("is_success", "metric")}
                    records.append(_record(info, returns[i], lengths[i]))
                returns[i], lengths[i] = 0.0, 0
            restarted = done
    finally:
        vec.close()
    return steps
