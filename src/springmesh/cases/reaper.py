"""A watcher that ends a local Ray instance's helper processes when its driver is killed.

Ray ties its own processes to the driver (they die with it), but the two agents under the
raylet (``ray::DashboardAgent``, ``ray::RuntimeEnvAgent``) first try to tell the dead GCS that
the raylet died, with a timeout of 60 s written into Ray. Measured: after ``kill -9`` of a
sweep's driver they lived 62-63 s more, about 170 MB. This watcher, started beside a local
Ray instance, learns the driver's Ray processes while it lives; when its pipe from the driver
closes without the word ``done`` (the driver died), it kills those still alive.

Run as ``python -m springmesh.cases.reaper DRIVER_PID``; Linux only (it reads /proc).
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import sys
import time
from pathlib import Path

POLL = 0.5  # [s] between looks at the driver's processes
GRACE = 2.0  # [s] for Ray's own fate-sharing before this kills anything


def _stat(pid: int) -> tuple[int, int] | None:
    """(parent pid, start time) of a process, or None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2 :].split()  # after "pid (name) "
    return int(fields[1]), int(fields[19])


def _is_ray(pid: int) -> bool:
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False
    return b"ray" in cmd


def descendants(root: int) -> dict[int, int]:
    """Every process under ``root`` that belongs to Ray: pid -> start time."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit() and (st := _stat(int(entry))) is not None:
            children.setdefault(st[0], []).append(int(entry))
    out: dict[int, int] = {}
    todo = list(children.get(root, ()))
    while todo:
        pid = todo.pop()
        st = _stat(pid)
        if st is not None and pid != os.getpid() and _is_ray(pid):
            out[pid] = st[1]
        todo.extend(children.get(pid, ()))
    return out


def watch(driver: int) -> None:
    known: dict[int, int] = {}
    message = b""
    while True:
        ready, _, _ = select.select([sys.stdin.buffer], [], [], POLL)
        if ready:
            chunk = os.read(sys.stdin.fileno(), 64)
            if chunk:
                message += chunk
                if b"done" in message:  # the driver shut Ray down itself
                    return
                continue
            break  # end of file: the driver is gone
        known.update(descendants(driver))
    time.sleep(GRACE)
    for pid, started in known.items():
        st = _stat(pid)
        if st is not None and st[1] == started:  # the same process, not a reused pid
            with contextlib.suppress(OSError):  # gone meanwhile
                os.kill(pid, signal.SIGKILL)


if __name__ == "__main__":
    watch(int(sys.argv[1]))
