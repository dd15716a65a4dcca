"""The running simulation and what drives it: the loop thread, the action queue, stepping in
real time (or the grasp script), and the chart.

One loop thread owns the simulation. Other threads (viser's callbacks) never touch it: they
queue actions, which the loop runs between steps; a failing action becomes a message and the
loop carries on.
"""

from __future__ import annotations

import collections
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from springmesh import measure
from springmesh.engines import Simulation
from springmesh.errors import SpringmeshError
from springmesh.gripper import GraspRun
from springmesh.rest import check_state

CHART_PERIOD = 0.05  # [s] of simulated time between chart samples


class Chart:
    """Ring buffers of the live chart: time, D_mean, load contact force."""

    def __init__(self, length: int = 600) -> None:
        self.t: collections.deque[float] = collections.deque(maxlen=length)
        self.d_mean: collections.deque[float] = collections.deque(maxlen=length)
        self.force: collections.deque[float] = collections.deque(maxlen=length)

    def add(self, t: float, d: float, f: float) -> None:
        self.t.append(t)
        self.d_mean.append(d)
        self.force.append(f)

    def clear(self) -> None:
        for q in (self.t, self.d_mean, self.force):
            q.clear()

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.array(self.t), np.array(self.d_mean), np.array(self.force)


class Session:
    """A simulation (and the grasp run on it, if any), stepped by one loop thread.

    ``notify(text)`` reports to the user; ``on_step()`` runs after every step (recording).
    """

    def __init__(
        self,
        sim: Simulation,
        notify: Callable[[str], None],
        on_step: Callable[[], None] | None = None,
    ) -> None:
        self.notify = notify
        self.on_step = on_step
        self.lock = threading.RLock()  # held while the loop touches the simulation
        self._actions: queue.Queue[tuple[str, Callable[[], Any]]] = queue.Queue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.paused = False
        self.rtf = 0.0  # achieved real-time factor over the last second
        self.chart = Chart()
        self.sim = sim
        self.grasp: GraspRun | None = None
        self.grasp_result: dict[str, Any] | None = None
        self._anchor: tuple[float, float] | None = None  # (wall, simulated) time of real time
        self._rtf_window: collections.deque[tuple[float, float]] = collections.deque()
        self.install(sim)

    def install(self, sim: Simulation, grasp: GraspRun | None = None) -> None:
        """Run ``sim`` (with ``grasp`` driving it) from now on."""
        with self.lock:
            self.sim, self.grasp, self.grasp_result = sim, grasp, None
            self.chart.clear()
            self._anchor = None
            self._rtf_window.clear()

    # -- actions ------------------------------------------------------------------------------
    def request(self, name: str, fn: Callable[[], Any]) -> None:
        """Queue an action for the loop (thread-safe; what GUI callbacks do)."""
        self._actions.put((name, fn))

    def run_actions(self) -> int:
        """Run the queued actions; each failure is reported, never raised. Returns how many."""
        done = 0
        while True:
            try:
                name, fn = self._actions.get_nowait()
            except queue.Empty:
                return done
            done += 1
            try:
                fn()
            except SpringmeshError as e:
                self.notify(f"**{name} refused:** {e}")
            except Exception as e:  # the loop must survive anything a user can click
                self.notify(f"**{name} failed:** {type(e).__name__}: {e}")

    # -- stepping -------------------------------------------------------------------------------
    def set_paused(self, paused: bool) -> None:
        self.paused = bool(paused)
        self._anchor = None

    def advance(self, n: int = 1) -> None:
        """``n`` steps of the simulation (driven by the grasp script while one runs); raises
        SimulationError if it blew up."""
        sim = self.sim
        with self.lock:
            for _ in range(n):
                grasp = self.grasp
                if grasp is not None and not grasp.done:
                    grasp.step()
                    if grasp.done:
                        self._grasp_done(grasp)
                else:
                    sim.step(1)
                self._sample()
                if self.on_step is not None:
                    self.on_step()
            check_state(sim)

    def _grasp_done(self, grasp: GraspRun) -> None:
        r = self.grasp_result = grasp.result().to_dict()
        self.notify(
            f"grasp done: lift {r['lift_achieved']:.3f} of {r['lift_commanded']:.3f} m, "
            f"slip {r['slip'] * 1000:.1f} mm, peak force {r['peak_contact_force']:.2f} N"
        )

    def _sample(self) -> None:
        sim = self.sim
        if self.chart.t and sim.time < self.chart.t[-1] + CHART_PERIOD - 1e-9:
            return
        s = sim.state()
        d = measure.d_mean(sim.scene.topology.positions, s.node_positions, s.node_pinned)
        if self.grasp is not None:
            f = float(self.grasp.last_forces.max(initial=0.0))
        else:
            f = float(sim.contact_forces()[:, 2].sum()) if len(s.object_poses) else 0.0
        self.chart.add(s.time, d, f)

    def step_realtime(self, max_wall: float) -> int:
        """The steps that real time asks for since the last call, for at most ``max_wall``
        seconds (slower than real time: no backlog builds up). A simulation that blows up
        pauses, with the cause reported. Returns the steps taken."""
        if self.paused:
            return 0
        sim = self.sim
        dt = sim.scene.dt
        now = time.perf_counter()
        if self._anchor is None:
            self._anchor = (now, sim.time)
        due = int((now - self._anchor[0]) / dt - (sim.time - self._anchor[1]) / dt + 1e-9)
        steps = 0
        try:
            while steps < due and time.perf_counter() - now < max_wall:
                self.advance(1)
                steps += 1
        except SpringmeshError as e:
            self.set_paused(True)
            self.notify(f"**paused:** {e}")
        if steps < due:
            self._anchor = (time.perf_counter(), sim.time)
        w = self._rtf_window
        w.append((time.perf_counter(), sim.time))
        while len(w) > 2 and w[-1][0] - w[0][0] > 1:
            w.popleft()
        (w0, s0), (w1, s1) = w[0], w[-1]
        self.rtf = (s1 - s0) / (w1 - w0) if w1 > w0 else 0.0
        return steps

    # -- the loop ---------------------------------------------------------------------------------
    def run(
        self,
        tick: Callable[[float], Any],
        duration: float | None = None,
        steps: int | None = None,
        fps: float = 30.0,
    ) -> dict[str, float]:
        """Call ``tick(max_wall)`` ``fps`` times a second until :meth:`stop`, ``duration``
        wall seconds or ``steps`` simulated steps. Returns simulated and wall time (a rebuild
        restarts the simulated clock)."""
        w0 = time.perf_counter()
        t_end = None if duration is None else w0 + duration
        sim0 = self.sim
        start = round(sim0.time / sim0.scene.dt)
        sim_t0 = sim0.time
        while not self._stop.is_set():
            t0 = time.perf_counter()
            tick(0.8 / fps)
            if t_end is not None and time.perf_counter() >= t_end:
                break
            if steps is not None and round(self.sim.time / self.sim.scene.dt) - start >= steps:
                break
            self._stop.wait(max(0.0, 1 / fps - (time.perf_counter() - t0)))
        wall = time.perf_counter() - w0
        simulated = self.sim.time - (sim_t0 if self.sim is sim0 else 0.0)
        return {"sim_time": simulated, "wall_time": wall, "real_time_factor": simulated / wall}

    def start(self, run: Callable[[], Any]) -> None:
        """Run ``run`` (a loop around :meth:`run`) on a background thread."""
        self._thread = threading.Thread(target=run, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the loop and wait for its thread."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
