"""What an agent moves: the parallel-jaw hand (cloth tasks) and a probe (the pad press).

Both are an engine's kinematic boxes (the KinematicBodies capability). An action sets rates;
each physics step the tool moves by one step of them: ``path`` gives the engine where its boxes
will be after each step of the action (engines.step_along hands the path over in one call
where the engine can take it), so contacts see a moving box, never a teleport.
"""

from __future__ import annotations

import math

import numpy as np

from springmesh.engines import KinematicBodies, Simulation
from springmesh.errors import UnsupportedSceneError
from springmesh.gripper import Gripper, GripperSpec


def kinematic(sim: Simulation, tool: str) -> KinematicBodies:
    """``sim`` as KinematicBodies, or the refusal that names what needed them."""
    if not isinstance(sim, KinematicBodies):
        raise UnsupportedSceneError(
            f"the {tool} is made of kinematic bodies, which engine {sim.engine!r} does not provide"
        )
    return sim


def _yaw_times(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(S, 4) yaw quaternions (w, 0, 0, z) times (S, 2, 4) quaternions: the pads' world
    orientations, in arrays (the Hamilton product with x = y = 0). Written out because this
    is the env step's hot path: 23 us for 5 steps, where rotations.quat_multiply (scipy)
    takes 130 us, a tenth of an env step."""
    w, z = q[:, None, 0:1], q[:, None, 3:4]
    pw, px, py, pz = (p[..., i : i + 1] for i in range(4))
    return np.concatenate(
        [w * pw - z * pz, w * px - z * py, w * py + z * px, w * pz + z * pw], axis=-1
    )


class Hand:
    """A gripper pointing down, moved by rates: translation (3), yaw (1), and an opening command.

    Action (5,) in [-1, 1]: velocity = a[:3] * hand_speed [m/s]; yaw rate = a[3] * yaw_speed
    [rad/s]; a[4] maps linearly to the commanded opening, -1 the closed grip (``grip`` [m],
    narrower than a node so that the pads squeeze it) and +1 the gripper's full stroke. The
    fingers move toward the command at the gripper's top speed. With ``grip_force`` [N] they
    close as a real gripper's force setting does: they stop where the pads squeeze with that
    force and hold it (``Gripper``'s controller, one step an action, on the squeeze the last
    step measured). The hand stays in ``bounds``.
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
        grip_force: float | None = None,
    ) -> None:
        self.sim = kinematic(sim, "hand")
        self.grip_force = grip_force  # checked by each command (Gripper.command)
        self.squeeze = 0.0  # the force the pads pressed with over the last step [N]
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
            self.sim.add_kinematic_box(h, p, q, spec.pad_friction, f"pad_{i}")
            for i, (h, p, q) in enumerate(self.gripper.pad_boxes())
        ]

    def _quat(self) -> np.ndarray:
        return np.array([math.cos(self.yaw / 2), 0.0, 0.0, math.sin(self.yaw / 2)])

    def command(self, action: np.ndarray) -> None:
        self._rates = action[:3] * self.hand_speed, float(action[3]) * self.yaw_speed
        s = (float(action[4]) + 1) / 2
        opening = self.grip + s * (self.spec.stroke_max - self.grip)
        self.gripper.command(opening, force=self.grip_force)

    @property
    def closing(self) -> bool:
        """The fingers are commanded to the closed grip."""
        return self.gripper.target <= self.grip + 1e-12

    @property
    def settled(self) -> bool:
        """The fingers are where their command leaves them: at its opening, or, closing with
        a grip force, squeezing within 10 % of it."""
        g = self.gripper
        if g.force is not None and g.target < g.opening:
            return abs(self.squeeze - g.force) <= 0.1 * g.force
        return not g.moving

    def path(self, dt: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """The pads' poses after each of the next ``steps`` physics steps of the commanded
        rates, (steps, 2, 3) and (steps, 2, 4); the hand ends where the path does. Arrays and
        trigonometry for a hand that only yaws: scipy's Rotation, one step at a time, cost 60 %
        of an env step."""
        v, w = self._rates
        g = self.gripper
        i = np.arange(1, steps + 1, dtype=float)
        # Constant rates: the cumulative motion clipped is the motion clipped step by step.
        centre = np.clip(g.position + np.outer(i * dt, v), self.lo, self.hi)
        yaw = self.yaw + w * dt * i
        if g.force is not None and g.target < g.opening:  # closing to the grip force
            forces, _ = self.sim.kinematic_contact_forces()
            self.squeeze = g.squeeze(forces[self.pads])
            start = g.opening
            g.update(dt * steps, self.squeeze)  # the action's end, then the way there
            end, g.opening = g.opening, start
            opening = start + (end - start) * i / steps
        else:
            gap = g.target - g.opening
            opening = g.opening + math.copysign(1.0, gap) * np.minimum(abs(gap), g.speed * dt * i)
        local, local_q = self.spec.table.pads(opening)  # (steps, 2, 3), (steps, 2, 4)
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        pads = centre[:, None] + np.stack(
            [c * local[..., 0] - s * local[..., 1], s * local[..., 0] + c * local[..., 1],
             local[..., 2]], axis=-1,
        )  # fmt: skip
        zero = np.zeros(steps)
        q = np.stack([np.cos(yaw / 2), zero, zero, np.sin(yaw / 2)], axis=1)
        pad_q = _yaw_times(q, local_q)
        last_centre = centre[-2] if steps > 1 else g.position
        last_opening = opening[-2] if steps > 1 else g.opening
        self.velocity = (centre[-1] - last_centre) / dt
        self.opening_rate = (opening[-1] - last_opening) / dt
        self.yaw_rate = w
        self.yaw = math.remainder(float(yaw[-1]), math.tau)
        # finite by construction: set directly, not through set_pose's checks
        g.position, g.opening, g.quaternion = centre[-1].copy(), float(opening[-1]), q[-1].copy()
        return pads, pad_q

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
        self.sim = kinematic(sim, "probe")
        self.half_size = np.asarray(half_size, float)
        self.position = np.asarray(position, float).copy()
        self.speed, (self.lo, self.hi) = speed, bounds
        self.velocity = self._rate = 0.0
        self.box = self.sim.add_kinematic_box(self.half_size, self.position, (1, 0, 0, 0),
                                              friction, "probe")  # fmt: skip

    def command(self, action: np.ndarray) -> None:
        self._rate = float(action[0]) * self.speed

    def path(self, dt: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """The probe's poses after each of the next ``steps`` physics steps, (steps, 1, 3) and
        (steps, 1, 4)."""
        i = np.arange(1, steps + 1, dtype=float)
        z = np.clip(self.position[2] + self._rate * dt * i, self.lo, self.hi)
        last = z[-2] if steps > 1 else self.position[2]
        self.velocity = float(z[-1] - last) / dt
        at = np.repeat(self.position[None], steps, axis=0)
        at[:, 2] = z
        self.position = at[-1].copy()
        q = np.zeros((steps, 1, 4))
        q[:, :, 0] = 1.0
        return at[:, None], q

    def force(self) -> float:
        """The pad's push on the probe along +z over the last step [N]."""
        forces, _ = self.sim.kinematic_contact_forces()
        return float(forces[self.box, 2])

    def observation(self) -> np.ndarray:
        return np.array([self.position[2], self.velocity, self.force()])

    def boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.position[None], np.array([[1.0, 0, 0, 0]]), self.half_size[None]
