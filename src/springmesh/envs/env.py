"""One task environment: a scene, an engine's simulation of it, a tool, and a task.

The env owns what every task shares: settings, building the simulation at each reset, the
actions (checked, clipped), ``action_repeat`` physics steps per env step, observations,
termination, truncation and frames. A task (``tasks``) says what the scene is, how an episode
starts, and what is rewarded and measured.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from springmesh import engines
from springmesh.envs.config import split_kwargs
from springmesh.envs.tools import Hand, Probe
from springmesh.errors import ParameterError, SimulationError
from springmesh.gripper import PAD_COLOR, PALM_COLOR
from springmesh.rest import check_state

SETTLE_STEPS = 10  # physics steps a cloth rests on the ground before an episode starts


class SpringmeshEnv(gym.Env):
    """A springmesh task as a Gymnasium environment (see docs/envs.md)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, task_type: type, env_id: str, **kwargs: Any) -> None:
        self.config, self.task = split_kwargs(kwargs, task_type, env_id)
        cfg = self.config
        self.env_id = env_id
        self.render_mode = cfg.render_mode
        self.task.configure(cfg)
        self.topology = self.task.topology
        self.horizon = cfg.horizon or self.task.horizon
        self.options = engines.make_options(cfg.engine, self.task.engine_options(cfg))
        self.dt_env = self.task.base_scene.dt * cfg.action_repeat
        self.metadata = {**self.metadata, "render_fps": round(1 / self.dt_env)}
        self.keypoints = keypoint_nodes(self.topology, cfg.keypoints)
        n_act = Probe.ACTION_SIZE if self.task.tool == "probe" else Hand.ACTION_SIZE
        self.action_space = gym.spaces.Box(-1.0, 1.0, (n_act,), np.float32)
        self.observation_space = self._observation_space()
        self.sim: engines.Simulation | None = None
        self.tool: Hand | Probe | None = None
        self._renderer = None
        self.steps = 0

    # -- spaces ------------------------------------------------------------------------------
    def _observation_space(self) -> gym.spaces.Box:
        cfg = self.config
        if cfg.obs_mode == "rgb":
            return gym.spaces.Box(0, 255, (cfg.height, cfg.width, 3), np.uint8)
        if cfg.obs_mode == "points":
            shape: tuple[int, ...] = (self.topology.n_nodes, 3)
        else:
            tool = Probe.STATE_SIZE if self.task.tool == "probe" else Hand.STATE_SIZE
            shape = (tool + 6 * len(self.keypoints) + self.task.goal_size,)
        return gym.spaces.Box(-np.inf, np.inf, shape, np.float32)

    # -- episode -----------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        rng = self.np_random
        scene = self.task.scene(rng)
        self.scene = scene
        self.fresh_simulation()
        self.tool = self.task.start(self, rng)
        self.steps = 0
        self._blew_up = None
        info = self.task.evaluate(self)[1]
        return self._observation(), self._info(info)

    def fresh_simulation(self) -> engines.Simulation:
        """This episode's scene built anew on the engine, the cloth settled on the ground."""
        self.sim = engines.build(self.scene, self.config.engine, self.options)
        self.sim.step(SETTLE_STEPS)
        return self.sim

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self.sim is None or self.tool is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = check_action(action, self.action_space.shape)
        self.tool.command(a)
        dt = self.scene.dt
        try:
            engines.step_along(self.sim, *self.tool.path(dt, self.config.action_repeat))
            check_state(self.sim)
        except SimulationError as e:  # the episode ends with its cause, not with NaN
            self._blew_up = str(e)
        self.steps += 1
        if self._blew_up is not None:
            obs = np.nan_to_num(self._observation(), nan=0.0, posinf=0.0, neginf=0.0)
            info = {"is_success": False, "metric": float("nan"), "error": self._blew_up}
            return obs, self.task.failure_reward, True, False, self._info(info)
        reward, info = self.task.evaluate(self)
        terminated = bool(info["is_success"]) and self.task.ends_on_success
        truncated = not terminated and self.steps >= self.horizon
        return self._observation(), float(reward), terminated, truncated, self._info(info)

    def _info(self, info: dict[str, Any]) -> dict[str, Any]:
        return {**info, "time": self.sim.time if self.sim is not None else 0.0}

    # -- observations ------------------------------------------------------------------------
    def _observation(self) -> np.ndarray:
        mode = self.config.obs_mode
        if mode == "rgb":
            return self._frame()
        s = self.sim.state()
        if mode == "points":
            return s.node_positions.astype(np.float32)
        k = self.keypoints
        return np.concatenate([
            self.tool.observation(), s.node_positions[k].ravel(), s.node_velocities[k].ravel(),
            self.task.goal(self),
        ]).astype(np.float32)  # fmt: skip

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() needs render_mode='rgb_array' at make()")
            return None
        if self.sim is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        return self._frame()

    def _frame(self) -> np.ndarray:
        from springmesh.viewer.render import FrameData, Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.config.width, self.config.height)
            self._renderer.fit(self.task.view_points())
        s = self.sim.state()
        c, q, h = self.tool.boxes()
        colors = np.array([PAD_COLOR, PAD_COLOR, PALM_COLOR][: len(c)])
        ground = self.scene.ground.height if self.scene.ground is not None else None
        frame = FrameData(
            s.node_positions, self.topology.triangles, box_centres=c, box_quats=q,
            box_halves=h, box_colors=colors, ground=ground, color_range=self.task.color_range,
        )  # fmt: skip
        return self._renderer.render(frame)

    def close(self) -> None:
        self.sim = self.tool = None
        self._renderer = None


def check_action(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """The action as float64 in [-1, 1] (clipped); a wrong shape or a non-finite value is
    refused before anything moves."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError("action", action, f"must be numbers of shape {shape}") from None
    if a.shape != shape:
        raise ParameterError("action", f"shape {a.shape}", f"must have shape {shape}")
    if not np.isfinite(a).all():
        raise ParameterError("action", a.tolist(), "must be finite (no NaN or inf)")
    return np.clip(a, -1.0, 1.0)


def keypoint_nodes(topology: Any, per_side: int) -> np.ndarray:
    """A fixed subsample of the top layer: the nodes nearest a per_side x per_side lattice over
    its rest extent (fewer where the mesh has fewer nodes), in lattice order."""
    top = np.flatnonzero(topology.layer == 0)
    p = topology.positions[top, :2]
    lo, hi = p.min(axis=0), p.max(axis=0)
    u = np.linspace(0.0, 1.0, per_side)
    lattice = lo + (hi - lo) * np.stack(np.meshgrid(u, u, indexing="ij"), -1).reshape(-1, 2)
    nearest = np.argmin(((lattice[:, None, :] - p[None]) ** 2).sum(-1), axis=1)
    _, first = np.unique(nearest, return_index=True)
    return top[nearest[np.sort(first)]]
