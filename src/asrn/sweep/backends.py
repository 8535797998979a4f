"""Where units run: the worker side of a unit, a local process pool, Ray, and the memory check
of a pool.

A backend yields ``(unit, record)`` as units finish, in any order. Workers (a local process pool,
or Ray tasks on any machine of a cluster) return plain data to the driver; only the driver
writes, so a cluster needs no shared file system and nothing is pickled to disk. A worker looks
its experiment up by name (it is a fresh process); the reaper (:mod:`asrn.sweep._reaper`) ends a
local Ray cluster with its driver.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Iterator
from typing import Any

import numpy as np

from asrn._io import clean_terminal
from asrn._validate import check_memory
from asrn.experiments.registry import Experiment, experiment_extra, get_experiment
from asrn.sweep import _reaper
from asrn.sweep.spec import RESERVED_COLUMNS, Unit
from asrn.sweep.store import SweepDirError

BACKENDS = ("local", "ray")
WORKER_BYTES = 160 * 2**20
"""Memory of one worker process of a light experiment before its unit allocates anything (Python,
numpy, numba: 150 MiB measured as the peak resident size of such a process)."""
DEEP_WORKER_BYTES = 512 * 2**20
"""The same for an experiment that needs an extra (torch and Stable-Baselines3, or JAX): about
400 MiB measured for a torch + SB3 process with a small network, plus its run's buffers."""


def worker_bytes(experiment: Experiment | None) -> int:
    """What one worker process of ``experiment`` takes: its registry entry's ``worker_bytes``
    when it says, else by what it imports (:data:`DEEP_WORKER_BYTES` for an experiment that
    needs an extra, :data:`WORKER_BYTES` otherwise)."""
    if experiment is None:
        return WORKER_BYTES
    if experiment.worker_bytes is not None:
        return int(experiment.worker_bytes)
    return DEEP_WORKER_BYTES if experiment_extra(experiment.name) else WORKER_BYTES


def check_pool(
    workers: int | None, n_units: int, address: str | None, experiment: Experiment | None = None
) -> None:
    """Refuse a pool of more worker processes than memory holds, each counted at what a worker
    of ``experiment`` takes (:func:`worker_bytes`). ``workers`` as asked is counted, not capped
    at the number of units: a huge ``--workers`` is refused, not quietly cut down; the default
    (all cores) counts only as many workers as there are units."""
    if address is None:
        n = min(default_workers(), n_units) if workers is None else workers
        check_memory(n * worker_bytes(experiment), f"a pool of {n} worker processes (--workers {workers})")


# --------------------------------------------------------------------------------------------
# One unit (runs in a worker)
# --------------------------------------------------------------------------------------------


def execute_unit(
    experiment: str, params: dict[str, Any], seed: int, spawn_key: tuple[int, ...], workdir: str | None = None
) -> dict[str, Any]:
    """Run one unit and return its record; an exception becomes a ``failed`` record.

    Runs in a worker process: arguments and result are plain data. ``workdir`` is the sweep's
    directory, handed to an experiment that keeps files of its own (``Experiment.workdir``).
    """
    start = time.perf_counter()
    _one_thread_per_unit()
    try:
        exp = get_experiment(experiment)
        # The bare int under seeding="common", so that a unit equals a direct call with its seed.
        seed_arg = np.random.SeedSequence(seed, spawn_key=spawn_key) if spawn_key else seed
        extra = (workdir,) if exp.workdir else ()
        result = _check_result(exp.run(exp.make_params(params), seed_arg, *extra), params)
        record = {"status": "ok", "result": result, "error": "", "traceback": ""}
    except Exception as err:  # a unit's failure is data, the sweep goes on
        record = {"status": "failed", "result": {}, "error": _one_line(err), "traceback": traceback.format_exc()}
    record["seconds"] = time.perf_counter() - start
    return record


def _one_thread_per_unit() -> None:
    # A sweep runs one unit per core; a unit that also spread over every core (numba's prange)
    # would oversubscribe the machine. Results do not depend on the thread count.
    if "numba" not in sys.modules:
        os.environ.setdefault("NUMBA_NUM_THREADS", "1")  # read when numba is first imported
        return
    import numba

    if numba.get_num_threads() != 1:
        numba.set_num_threads(1)


def _one_line(err: BaseException) -> str:
    return f"{type(err).__name__}: {err}".replace("\r", " ").replace("\n", " ").strip()


def _check_result(result: Any, params: dict[str, Any]) -> dict[str, Any]:
    if not isinstance(result, dict):
        raise TypeError(f"experiment returned {type(result).__name__}, expected a dict of scalars")
    out = {}
    for key, value in result.items():
        if not isinstance(key, str) or not key.isidentifier():
            raise TypeError(f"result key {key!r} is not an identifier")
        if isinstance(value, np.generic):
            value = value.item()
        # Experiments often echo their variant or seed; the table has those columns already.
        if key == "seed" or (key in params and value == params[key]):
            continue
        if key in RESERVED_COLUMNS or key in params:
            raise TypeError(f"result key {key!r} clashes with a table column of the same name")
        if not isinstance(value, bool | int | float | str):
            raise TypeError(f"result {key!r} is {type(value).__name__}, expected int, float, bool or str")
        out[key] = value
    return out


# --------------------------------------------------------------------------------------------
# Backends: each yields (unit, record) as units finish, in any order
# --------------------------------------------------------------------------------------------


def _die_with_parent(parent: int) -> None:
    """Worker initializer: end this process within a second of the driver's death, by any signal.

    On Linux the kernel sends SIGKILL when the parent dies (``PR_SET_PDEATHSIG``); everywhere a
    daemon thread polls the parent's pid as well (a worker whose parent died is re-parented, so
    ``getppid`` changes). Without this a worker blocked on its task pipe outlives a killed
    driver forever.
    """
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the driver died before the line above ran
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="asrn-parent-watchdog", daemon=True).start()


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def local(
    experiment: str, units: list[Unit], workers: int, workdir: str | None = None
) -> Iterator[tuple[Unit, dict[str, Any]]]:
    """Units on a process pool; a worker that dies takes down only the unit it ran.

    When a worker dies (killed, out of memory, a crash in native code) the pool breaks and which
    unit it ran is unknown. The units left are then rerun on a pool of one worker, which runs them
    in submission order: the next break there names its unit exactly, which is recorded as failed,
    and the sweep goes back to all its workers.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    # "spawn": workers start clean, with no copy of the driver's threads or locks (numba and
    # BLAS thread pools do not survive a fork reliably).
    ctx = multiprocessing.get_context("spawn")
    remaining = list(units)
    size = workers
    while remaining:
        broken = False
        pool = ProcessPoolExecutor(
            max_workers=size, mp_context=ctx, initializer=_die_with_parent, initargs=(os.getpid(),)
        )
        finished = False
        try:
            futures = {
                pool.submit(execute_unit, experiment, u.params, u.seed, u.spawn_key, workdir): u for u in remaining
            }
            for fut in as_completed(futures):
                try:
                    record = fut.result()
                except BrokenProcessPool:
                    broken = True
                    break
                unit = futures[fut]
                remaining.remove(unit)
                yield unit, record
            finished = True
        finally:
            _close_pool(pool, wait=finished or broken)
        if not broken:
            return
        if size > 1:
            size = 1
            continue
        culprit = remaining.pop(0)
        error = "worker process died while running this unit (killed, out of memory, or a crash in native code)"
        yield culprit, {"status": "failed", "result": {}, "error": error, "traceback": "", "seconds": 0.0}
        size = workers


def _close_pool(pool: Any, wait: bool) -> None:
    """Shut the pool down; when the sweep stops early (an error, Ctrl-C), end its workers now
    instead of waiting for the units they are running."""
    if wait:
        pool.shutdown(wait=True)
        return
    processes = list(getattr(pool, "_processes", {}).values())  # private, but the only handle
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.terminate()
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.join(timeout=5)


def ray(
    experiment: str, units: list[Unit], workers: int, address: str | None, workdir: str | None = None
) -> Iterator[tuple[Unit, dict[str, Any]]]:
    try:
        import ray
    except ImportError as err:
        raise ValueError("--backend ray needs Ray: pip install 'asrn[ray]'") from err

    # No usage reports leave the machine.
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    started = False
    reaper = None
    pending: dict[Any, Unit] = {}
    if not ray.is_initialized():
        reaper = _ray_init(ray, address, workers)
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(execute_unit)
        pending = {task.remote(experiment, u.params, u.seed, u.spawn_key, workdir): u for u in units}
        while pending:
            # Take every result that is ready (at least one), not one per call: with thousands of
            # small units a call per unit would dominate.
            first, rest = ray.wait(list(pending), num_returns=1)
            more = ray.wait(rest, num_returns=len(rest), timeout=0)[0] if rest else []
            done = first + more
            for ref in done:
                unit = pending.pop(ref)
                try:
                    record = ray.get(ref)
                except Exception as err:  # the worker process died, or the node went away
                    record = {"status": "failed", "result": {}, "error": _one_line(err), "traceback": ""}
                    record["seconds"] = 0.0
                yield unit, record
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
        _reaper.stop(reaper)


RAY_CONNECT_TIMEOUT = 60.0
"""Seconds to wait for ``ray.init`` to join a cluster before giving up with a message."""


def check_address(address: str | None) -> None:
    """Refuse at once a ``HOST:PORT`` where nothing listens (``ray.init`` would retry for minutes)."""
    if not address or address == "auto" or "://" in address:
        return
    host, _, port = address.rpartition(":")
    try:
        import socket

        socket.create_connection((host or "127.0.0.1", int(port)), timeout=10).close()
    except (OSError, ValueError) as err:
        raise SweepDirError(
            f"--address {clean_terminal(address)}: no Ray cluster answers there "
            f"({getattr(err, 'strerror', None) or clean_terminal(err)}); start one with `ray start --head`, "
            "or leave --address out for a local one"
        ) from None


def _ray_init(ray: Any, address: str | None, workers: int) -> Any:
    """Start a local cluster whose processes die with this one (returns the watchdog that sees to
    it, :mod:`asrn.sweep._reaper`), or join one, failing with a message instead of hanging when
    the address does not answer."""
    if not address:
        reaper = _reaper.start()
        try:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        except BaseException:
            _reaper.stop(reaper)
            raise
        return reaper
    shown = clean_terminal(address)
    check_address(address)
    outcome: dict[str, BaseException | None] = {}

    def connect() -> None:
        try:
            ray.init(address=address, log_to_driver=False)
            outcome["error"] = None
        except BaseException as err:  # reported by the caller's thread
            outcome["error"] = err

    thread = threading.Thread(target=connect, name="asrn-ray-connect", daemon=True)
    thread.start()
    thread.join(RAY_CONNECT_TIMEOUT)
    if "error" not in outcome:
        raise SweepDirError(f"--address {shown}: the Ray cluster did not answer within {RAY_CONNECT_TIMEOUT:g} s")
    if outcome["error"] is not None:
        err = outcome["error"]
        raise SweepDirError(f"--address {shown}: cannot join the Ray cluster: {clean_terminal(err)}") from None
    return None
