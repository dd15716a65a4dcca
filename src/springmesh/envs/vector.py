"""A native vector env: N scenes of one task stepped together, parallel over cores.

Each env step runs every scene's ``action_repeat`` physics steps on ``workers`` threads, each
thread every workers-th scene (``batch.Workers``, as ``springmesh.Batch`` does). msd releases
Python's GIL inside each compiled step, so the physics of different scenes runs on different
cores; the glue between steps (the tools' targets, observations, rewards) is Python and takes
turns.
Arrays are (num_envs, ...); infos follow Gymnasium's vector convention (a "_key" mask beside
each key). ``autoreset_mode``: "next_step" (Gymnasium's default), "same_step" (the final
observation in ``info["final_obs"]``) or "disabled" (``reset(options={"reset_mask": m})``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from springmesh.batch import Workers
from springmesh.errors import ParameterError, check_int

MAX_ENVS = 4096
_MODES = {m.value.lower().replace("step", "_step"): m for m in AutoresetMode}


def _mode(value: Any) -> AutoresetMode:
    if isinstance(value, AutoresetMode):
        return value
    key = str(value).lower()
    if key not in _MODES:
        raise ParameterError("autoreset_mode", value, "must be one of " + ", ".join(_MODES))
    return _MODES[key]


class SpringmeshVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` independent scenes of ``env_id``, each with the same settings (kwargs)."""

    def __init__(
        self,
        env_id: str,
        num_envs: int = 1,
        workers: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        **kwargs: Any,
    ) -> None:
        from springmesh.envs import make_env

        n = check_int("num_envs", num_envs, 1)
        if n > MAX_ENVS:
            raise ParameterError("num_envs", num_envs, f"must be at most {MAX_ENVS}")
        self._workers = Workers(workers, n)  # refused before any scene is built
        self.workers = self._workers.count
        self.mode = _mode(autoreset_mode)
        first = make_env(env_id, **kwargs)  # refuses bad settings before N are built
        self.envs = [first] + [make_env(env_id, **kwargs) for _ in range(n - 1)]
        self.num_envs = n
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, n)
        self.action_space = batch_space(first.action_space, n)
        self.render_mode = first.render_mode
        self.metadata = {**first.metadata, "autoreset_mode": self.mode}
        self.spec = None
        self._needs_reset = np.zeros(n, bool)
        self._obs = np.zeros(self.observation_space.shape, self.observation_space.dtype)

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is None or isinstance(seed, int):
            seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ParameterError("seed", seed, f"must be one seed per env ({self.num_envs})")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, bool)
        else:
            mask = np.asarray(mask)
            if mask.dtype != bool or mask.shape != (self.num_envs,):
                raise ParameterError("reset_mask", mask, f"must be {self.num_envs} booleans")
        results = self._workers.map(
            lambda i: self.envs[i].reset(seed=seeds[i], options=options) if mask[i] else None
        )
        obs, infos = self._obs, {}
        for i, r in enumerate(results):
            if r is not None:
                obs[i] = r[0]
                infos = self._add_info(infos, r[1], i)
        self._needs_reset[mask] = False
        return obs.copy(), infos

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        from springmesh.envs.env import check_action

        shape = self.action_space.shape
        a = check_action(actions, shape)  # every action checked before any scene moves
        mode = self.mode

        def one(i: int):
            env = self.envs[i]
            if mode is AutoresetMode.NEXT_STEP and self._needs_reset[i]:
                o, info = env.reset()
                return o, 0.0, False, False, info
            if mode is AutoresetMode.DISABLED and self._needs_reset[i]:
                raise ParameterError(
                    "step", f"env {i} ended", "needs reset(options={'reset_mask': ...}) first"
                )
            o, r, term, trunc, info = env.step(a[i])
            if mode is AutoresetMode.SAME_STEP and (term or trunc):
                final = {"final_obs": o, "final_info": info}
                o, info = env.reset()
                info = {**info, **final}
            return o, r, term, trunc, info

        results = self._workers.map(one)
        n = self.num_envs
        rewards, terms, truncs = np.zeros(n), np.zeros(n, bool), np.zeros(n, bool)
        infos: dict[str, Any] = {}
        for i, (o, r, term, trunc, info) in enumerate(results):
            self._obs[i] = o
            rewards[i], terms[i], truncs[i] = r, term, trunc
            infos = self._add_info(infos, info, i)
        if mode is not AutoresetMode.SAME_STEP:
            self._needs_reset = terms | truncs
        return self._obs.copy(), rewards, terms, truncs, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("render() needs render_mode='rgb_array' at make_vec()")
            return None
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()
        self._workers.close()
