"""What an agent moves: the parallel-jaw hand (cloth tasks) and a probe (the pad press).

Both are an engine's kinematic boxes (the KinematicBodies capability). An action sets rates;
each physics step the tool moves by one step of them and tells the engine where its boxes will
be after the step, so contacts see a moving box, never a teleport.
"""

from __future__ import annotations

import math

import numpy as np

from springmesh.engines import KinematicBodies, Simulation
from springmesh.errors import UnsupportedSceneError
from springmesh.gripper import Gripper, GripperSpec


def kinematic(sim: Simulation, task: str) -> KinematicBodies:
    if not isinstance(sim, KinematicBodies):
        raise UnsupportedSceneError(
            f"task {task!r} needs kinematic bodies, which engine {sim.engine!r} does not provide"
        )
    return sim


class Hand:
    """A gripper pointing down, moved by rates: translation (3), yaw (1), and an opening command.

    Action (5,) in [-1, 1]: velocity = a[:3] * hand_speed [m/s]; yaw rate = a[3] * yaw_speed
    [rad/s]; a[4] maps linearly to the commanded opening, -1 the closed grip (``grip`` [m],
    narrower than a node so that the pads squeeze it) and +1 the gripper's full stroke. The
    fingers move toward the command at the gripper's top speed. The hand stays in ``bounds``.
    """

    ACTION_SIZE = 5
    STATE_SIZE = 11  # position 3, cos/sin yaw 2, opening 1, velocity 3, yaw rate 1, opening rate 1

    def __init__(
        self,
        sim: Simulation,
        spec: GripperSpec,
        position: np.ndarray,
        yaw: float,
        grip: float,
        hand_speed: float,
        yaw_speed: float,
        bounds: tuple[np.ndarray, np.ndarray],
    ) -> None:
        self.sim = kinematic(sim, "cloth")
        self.spec, self.grip = spec, grip
        self.hand_speed, self.yaw_speed = hand_speed, yaw_speed
        self.lo, self.hi = bounds
        self.yaw = float(yaw)
        self.gripper = Gripper(spec, np.clip(position, self.lo, self.hi), self._quat(), None)
        self.velocity = np.zeros(3)
        self._rates = np.zeros(3), 0.0
        self.yaw_rate = 0.0
        self.opening_rate = 0.0
        self.pads = [
            self.sim.add_kinematic_box(spec.pad_half_size, p, self.gripper.quaternion,
                                       spec.pad_friction, f"pad_{i}")
            for i, p in enumerate(self.gripper.pad_positions())
        ]  # fmt: skip

    def _quat(self) -> np.ndarray:
        return np.array([math.cos(self.yaw / 2), 0.0, 0.0, math.sin(self.yaw / 2)])

    def _pad_positions(self) -> np.ndarray:
        """Gripper.pad_positions for a hand that only yaws: trigonometry instead of scipy's
        Rotation, which took 60 % of an env step in the per-physics-step path."""
        g = self.gripper
        reach = g.opening / 2 + self.spec.pad_size[0] / 2
        off = reach * np.array([math.cos(self.yaw), math.sin(self.yaw), 0.0])
        return np.stack([g.position + off, g.position - off])

    def command(self, action: np.ndarray) -> None:
        self._rates = action[:3] * self.hand_speed, float(action[3]) * self.yaw_speed
        s = (float(action[4]) + 1) / 2
        self.gripper.command(self.grip + s * (self.spec.stroke_max - self.grip))

    def move(self, dt: float) -> None:
        """One physics step of the commanded rates: the pads' targets for the next step."""
        v, w = self._rates
        g = self.gripper
        new = np.clip(g.position + v * dt, self.lo, self.hi)
        self.velocity = (new - g.position) / dt
        self.yaw_rate = w
        self.yaw = math.remainder(self.yaw + w * dt, math.tau)
        before = g.opening
        g.position, g.quaternion = new, self._quat()  # finite by construction: no set_pose
        g.update(dt)
        self.opening_rate = (g.opening - before) / dt
        for pad, p in zip(self.pads, self._pad_positions(), strict=True):
            self.sim.set_kinematic_target(pad, p, g.quaternion)

    def observation(self) -> np.ndarray:
        g = self.gripper
        return np.concatenate([
            g.position, [math.cos(self.yaw), math.sin(self.yaw), g.opening],
            self.velocity, [self.yaw_rate, self.opening_rate],
        ])  # fmt: skip

    def pad_forces(self) -> tuple[np.ndarray, list[set[int]]]:
        """Contact force magnitude on each pad over the last step [N], and the nodes each
        touched."""
        forces, touched = self.sim.kinematic_contact_forces()
        return np.linalg.norm(forces[self.pads], axis=1), [touched[p] for p in self.pads]

    def boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.gripper.boxes()


class Probe:
    """A box pressed straight down, moved by a vertical rate: action (1,) in [-1, 1] times
    ``speed`` [m/s]. Its force is the contact force along +z on it over the last step."""

    ACTION_SIZE = 1
    STATE_SIZE = 3  # height, vertical velocity, measured force

    def __init__(
        self,
        sim: Simulation,
        half_size: np.ndarray,
        position: np.ndarray,
        speed: float,
        bounds: tuple[float, float],
        friction: float,
    ) -> None:
        self.sim = kinematic(sim, "press")
        self.half_size = np.asarray(half_size, float)
        self.position = np.asarray(position, float).copy()
        self.speed, (self.lo, self.hi) = speed, bounds
        self.velocity = self._rate = 0.0
        self.box = self.sim.add_kinematic_box(self.half_size, self.position, (1, 0, 0, 0),
                                              friction, "probe")  # fmt: skip

    def command(self, action: np.ndarray) -> None:
        self._rate = float(action[0]) * self.speed

    def move(self, dt: float) -> None:
        z = float(np.clip(self.position[2] + self._rate * dt, self.lo, self.hi))
        self.velocity = (z - self.position[2]) / dt
        self.position[2] = z
        self.sim.set_kinematic_target(self.box, self.position, (1.0, 0.0, 0.0, 0.0))

    def force(self) -> float:
        """The pad's push on the probe along +z over the last step [N]."""
        forces, _ = self.sim.kinematic_contact_forces()
        return float(forces[self.box, 2])

    def observation(self) -> np.ndarray:
        return np.array([self.position[2], self.velocity, self.force()])

    def boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.position[None], np.array([[1.0, 0, 0, 0]]), self.half_size[None]
