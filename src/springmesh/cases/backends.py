"""Running many independent tasks: on Ray (a local instance started for the run, or an
existing cluster) or on a local pool of spawned processes.

Both call ``fn(item)`` for each item (``fn`` a module-level function, ``item`` plain data)
and hand each result to ``on_result`` on the driver as it arrives, so that the driver writes
every record itself (a cluster's nodes need not share a file system). An exception raised by
``fn`` is the task's answer (``on_error``), never the end of the run. On Ray a task whose worker
process dies is retried once; a second death is reported through ``on_error`` too.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import traceback
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from springmesh.errors import ParameterError, check_int

BACKENDS = ("ray", "local")
MAX_WORKERS = 4096


def guarded(fn: Callable[[Any], Any], item: Any) -> tuple[str, Any]:
    """``("ok", fn(item))``, or ``("error", "Type: message")`` if it raised."""
    try:
        return "ok", fn(item)
    except Exception as e:  # a task's failure is its answer: the run goes on
        last = traceback.extract_tb(e.__traceback__)[-1:]
        where = f" ({last[0].filename.rsplit('/', 1)[-1]}:{last[0].lineno})" if last else ""
        return "error", f"{type(e).__name__}: {e}{where}"


def check_backend(backend: str, workers: int | None, address: str | None) -> None:
    if backend not in BACKENDS:
        raise ParameterError("backend", backend, "must be one of " + ", ".join(BACKENDS))
    if workers is not None:
        check_int("workers", workers, 1)
        if workers > MAX_WORKERS:
            raise ParameterError("workers", workers, f"must be at most {MAX_WORKERS}")
    if address is not None and backend != "ray":
        raise ParameterError("address", address, "joins a Ray cluster: needs --backend ray")
    if address is not None and not (isinstance(address, str) and address.strip()):
        raise ParameterError("address", address, "must be auto or HOST:PORT")


def run_tasks(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    on_result: Callable[[int, Any], None],
    on_error: Callable[[int, str], None],
    backend: str = "ray",
    workers: int | None = None,
    address: str | None = None,
) -> None:
    """Run ``fn`` over ``items``; ``on_result(i, value)`` or ``on_error(i, reason)`` for each
    item index i, in the order they finish. ``workers``: the most tasks running at once."""
    check_backend(backend, workers, address)
    if not items:
        return
    if backend == "ray":
        _run_ray(fn, items, on_result, on_error, workers, address)
    else:
        _run_local(fn, items, on_result, on_error, workers or os.cpu_count() or 1)


def _dispatch(i: int, answer: tuple[str, Any], on_result, on_error) -> None:
    status, value = answer
    if status == "ok":
        on_result(i, value)
    else:
        on_error(i, value)


def _run_local(fn, items, on_result, on_error, workers: int) -> None:
    if workers <= 1:
        for i, item in enumerate(items):
            _dispatch(i, guarded(fn, item), on_result, on_error)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    # spawn: a fresh interpreter per worker, nothing of an engine inherited by fork.
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(guarded, fn, item): i for i, item in enumerate(items)}
        for f in as_completed(futures):
            try:
                answer = f.result()
            except BrokenProcessPool as e:  # a worker died: the local pool cannot go on
                answer = ("error", f"worker lost: {e} (the ray backend retries such tasks)")
            _dispatch(futures[f], answer, on_result, on_error)


def ray_init(workers: int | None, address: str | None) -> bool:
    """Connect to Ray: the running instance, a cluster at ``address``, or a local instance
    of ``workers`` CPUs started now. True when this call started it (and must stop it)."""
    import ray

    if ray.is_initialized():
        return False
    quiet = dict(include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False)
    if address is not None:
        try:
            ray.init(address=address, **quiet)
        except (ConnectionError, ValueError, RuntimeError) as e:
            msg = " ".join(str(e).split())[:200]
            raise ParameterError("address", address, f"no Ray cluster there: {msg}") from None
    else:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no reporting from a local run
        _start_reaper()
        ray.init(num_cpus=workers or os.cpu_count() or 1, **quiet)
    return True


_reaper: subprocess.Popen | None = None


def _start_reaper() -> None:
    """The watcher that ends this local Ray instance's helpers if this driver is killed
    (``springmesh.cases.reaper``: they outlived a ``kill -9`` by a minute otherwise)."""
    global _reaper
    if sys.platform != "linux" or (_reaper is not None and _reaper.poll() is None):
        return
    _reaper = subprocess.Popen(
        [sys.executable, "-m", "springmesh.cases.reaper", str(os.getpid())],
        stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True,  # not in the terminal's group: a Ctrl-C is the driver's
    )  # fmt: skip


def _stop_reaper() -> None:
    """Ray was shut down by this driver: the watcher has nothing to do."""
    global _reaper
    if _reaper is None:
        return
    try:
        _reaper.stdin.write(b"done")
        _reaper.stdin.close()
        _reaper.wait(timeout=5)
    except (OSError, subprocess.TimeoutExpired):
        _reaper.kill()
    _reaper = None


def _run_ray(fn, items, on_result, on_error, workers: int | None, address: str | None) -> None:
    import ray

    started = ray_init(workers, address)
    try:
        # max_retries: Ray reruns a task whose worker process died (once); an exception in
        # fn is caught by guarded and is not retried (it would fail the same way again).
        task = ray.remote(num_cpus=1, max_retries=1, retry_exceptions=False)(guarded)
        cap = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        fn_ref = ray.put(fn)
        queue: Iterable[tuple[int, Any]] = iter(enumerate(items))
        pending: dict[Any, int] = {}
        more = True
        while more or pending:
            while more and len(pending) < cap:  # keep at most ``cap`` tasks in flight
                nxt = next(queue, None)
                if nxt is None:
                    more = False
                    break
                pending[task.remote(fn_ref, nxt[1])] = nxt[0]
            if not pending:
                break
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                i = pending.pop(ref)
                try:
                    answer = ray.get(ref)
                except ray.exceptions.RayError as e:  # the worker died twice, a lost node ...
                    answer = ("error", f"worker lost: {type(e).__name__}")
                _dispatch(i, answer, on_result, on_error)
    finally:
        if started:
            ray.shutdown()
            _stop_reaper()
