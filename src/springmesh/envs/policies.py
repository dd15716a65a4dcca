"""Baselines: a scripted policy per task and a random one.

The scripted policies are privileged: they read the simulation's state through the env (node
positions, the tool), not the observation, as SoftGym's and ManiSkill's scripted baselines do.
A policy is reset with its env's episode and called once per env step: ``policy(env)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from springmesh.envs.env import SpringmeshEnv
from springmesh.envs.tasks import CornerLift, Flatten, Fold, PadPress, diagonal_yaw
from springmesh.envs.tools import Hand
from springmesh.errors import check_choice

POLICIES = ("scripted", "random")
FOLD_LIFT = 0.04  # [m]: of the 0.04, 0.06, 0.1 and 0.12 tried, and a half-circle, the best
OPEN, CLOSE = 1.0, -1.0


def hand_action(env: SpringmeshEnv, target: np.ndarray, yaw: float, opening: float) -> np.ndarray:
    """Rates that take the hand to ``target`` and ``yaw`` as fast as allowed, without
    overshooting in one env step."""
    hand: Hand = env.tool  # type: ignore[assignment]
    cfg = env.config
    move = (np.asarray(target, float) - hand.gripper.position) / (cfg.hand_speed * env.dt_env)
    turn = math.remainder(yaw - hand.yaw, math.tau) / (cfg.yaw_speed * env.dt_env)
    return np.clip(np.r_[move, turn, opening], -1.0, 1.0)


class PickPlace:
    """Grasp ``node``, lift it ``lift`` above where it was, carry it to ``place`` (x, y) and set
    it down at ``place_height``, open and rise: hand targets, each held until reached."""

    def __init__(self, env: SpringmeshEnv, node: int, place: np.ndarray, lift: float,
                 place_height: float, yaw: float | None = None) -> None:  # fmt: skip
        self.node, self.place = node, np.asarray(place, float)[:2]
        self.lift, self.place_height = lift, place_height
        p = env.sim.state().node_positions[node]
        self.yaw = diagonal_yaw(p, env.task.centre) if yaw is None else yaw
        self.phase = 0
        self.steps: list[tuple[np.ndarray | None, float]] | None = None
        self.done = False

    def _plan(self, p: np.ndarray) -> list[tuple[np.ndarray | None, float]]:
        down = np.r_[self.place, self.place_height]
        return [
            (p + [0.0, 0.0, 0.05], OPEN),  # above the node, open
            (p, OPEN),  # down to it
            (None, CLOSE),  # close on it where the hand is
            (p + [0.0, 0.0, self.lift], CLOSE),  # lift
            (np.r_[self.place, p[2] + self.lift], CLOSE),  # carry
            (down, CLOSE),  # set down
            (None, OPEN),  # let go
            (down + [0.0, 0.0, 0.08], OPEN),  # rise
        ]

    def __call__(self, env: SpringmeshEnv) -> np.ndarray:
        hand: Hand = env.tool  # type: ignore[assignment]
        g = hand.gripper
        if self.steps is None:
            self.steps = self._plan(env.sim.state().node_positions[self.node])
        target, opening = self.steps[self.phase]
        if target is None:  # the fingers' move is the phase
            target = g.position
            reached = hand.settled and hand.closing == (opening == CLOSE)
        else:
            reached = float(np.linalg.norm(target - g.position)) < 2e-3
        if reached:
            self.phase += 1
            if self.phase == len(self.steps):
                self.done, self.phase = True, len(self.steps) - 1
        return hand_action(env, target, self.yaw, opening)

    @property
    def holding(self) -> bool:
        """Past the closing of the fingers."""
        return self.phase > 2


class CornerLiftScript:
    """Grasp the corner along the cloth's diagonal, lift it to the target height, hold."""

    def __init__(self, env: SpringmeshEnv) -> None:
        task: CornerLift = env.task  # type: ignore[assignment]
        self.pick = PickPlace(env, task.corner, np.zeros(2), task.lift, 0.0)

    def __call__(self, env: SpringmeshEnv) -> np.ndarray:
        task: CornerLift = env.task  # type: ignore[assignment]
        if not self.pick.holding:
            return self.pick(env)
        hand: Hand = env.tool  # type: ignore[assignment]
        p = env.sim.state().node_positions[task.corner]
        # Hold the hand where the corner is at the target height (the node sits in the
        # pads wherever they squeezed it).
        target = hand.gripper.position + [0.0, 0.0, task.target - p[2]]
        return hand_action(env, target, self.pick.yaw, CLOSE)


class FoldScript:
    """Lay the +x edge onto the -x edge: its two corners, one after the other, carried low to
    their mirrors across the centre line."""

    def __init__(self, env: SpringmeshEnv) -> None:
        task: Fold = env.task  # type: ignore[assignment]
        p = task.topology.positions
        cx = float(task.centre[0])
        right = np.flatnonzero(np.isclose(p[:, 0], p[:, 0].max()) & (task.topology.layer == 0))
        corners = [int(right[np.argmax(p[right, 1])]), int(right[np.argmin(p[right, 1])])]
        self.moves = [(c, np.r_[2 * cx - p[c, 0], p[c, 1]]) for c in corners]
        self.height = 2 * task.radius + 0.01
        self.pick: PickPlace | None = None

    def __call__(self, env: SpringmeshEnv) -> np.ndarray:
        if self.pick is None or self.pick.done:
            if not self.moves:
                return np.zeros(env.action_space.shape)
            node, place = self.moves.pop(0)
            # Low over the cloth (a high carry lifts the fold line and drags the other half).
            self.pick = PickPlace(env, node, place, FOLD_LIFT, self.height)
        return self.pick(env)


class FlattenScript:
    """Pick the corner farthest from where a flat cloth around today's centre would have it,
    carry it there, repeat; rest when every corner is within 2 cm."""

    def __init__(self, env: SpringmeshEnv) -> None:
        task: Flatten = env.task  # type: ignore[assignment]
        p = task.topology.positions
        top = np.flatnonzero(task.topology.layer == 0)
        q = p[top, :2] - task.centre[:2]
        self.corners = top[[np.argmax(q @ d) for d in ((1, 1), (1, -1), (-1, 1), (-1, -1))]]
        self.offsets = p[self.corners, :2] - p[:, :2].mean(axis=0)
        self.pick: PickPlace | None = None

    def __call__(self, env: SpringmeshEnv) -> np.ndarray:
        if self.pick is None or self.pick.done:
            x = env.sim.state().node_positions
            goals = x[:, :2].mean(axis=0) + self.offsets
            errors = np.linalg.norm(x[self.corners, :2] - goals, axis=1)
            worst = int(np.argmax(errors))
            if errors[worst] < 0.02:
                return np.zeros(env.action_space.shape)
            self.pick = PickPlace(env, int(self.corners[worst]), goals[worst], 0.15,
                                  2 * env.task.radius + 0.01)  # fmt: skip
        return self.pick(env)


class PressScript:
    """Down at full speed until touching, then the force error, proportionally."""

    gain = 0.3  # loop gain about 0.7 on the foam pad (4.7 N/mm under the probe)

    def __init__(self, env: SpringmeshEnv) -> None:
        pass

    def __call__(self, env: SpringmeshEnv) -> np.ndarray:
        task: PadPress = env.task  # type: ignore[assignment]
        force = env.tool.force()  # type: ignore[union-attr]
        if force < 0.05 * task.target_force:
            return np.array([-1.0])
        return np.clip([self.gain * (force - task.target_force) / task.target_force], -1, 1)


SCRIPTS: dict[type, Callable[[SpringmeshEnv], Callable[[SpringmeshEnv], np.ndarray]]] = {
    CornerLift: CornerLiftScript,
    Fold: FoldScript,
    Flatten: FlattenScript,
    PadPress: PressScript,
}


def make_policy(name: str, env: SpringmeshEnv, seed: int | None = None):
    """A fresh policy for ``env``'s episode that has just been reset."""
    check_choice("policy", name, POLICIES)
    if name == "random":
        rng = np.random.default_rng(seed)
        low, high = env.action_space.low, env.action_space.high
        return lambda _env: rng.uniform(low, high)
    return SCRIPTS[type(env.task)](env)
