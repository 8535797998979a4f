"""Processes: nothing a sweep driver started outlives it, and a cluster that does not answer is
reported instead of waited for.

The driver runs in a session of its own, so every process it starts (pool workers, the
multiprocessing resource tracker, a local Ray cluster's processes) is found by session id after
the driver is killed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from asrn.cli import main

SLOW_PROBE = """
experiment = "probe"
seeds = {{ start = 0, count = {count} }}
[params]
sleep = 60.0
"""


def _session(sid: int) -> dict[int, str]:
    """Live processes of session ``sid``: pid -> state (zombies, already dead, left out)."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        state, session = fields[0], int(fields[3])
        if session == sid and state not in ("Z", "X"):
            out[int(entry)] = state
    return out


def _start_driver(tmp_path: Path, *extra: str, count: int = 4) -> subprocess.Popen:
    spec = tmp_path / "slow.toml"
    spec.write_text(SLOW_PROBE.format(count=count))
    cmd = [sys.executable, "-m", "asrn", "sweep", str(spec), "--out", str(tmp_path / "out"), "--no-progress", *extra]
    # The driver stands for a command started at a terminal, where Ctrl-C is not ignored. A test
    # process started in the background by a non-interactive shell ignores SIGINT, and an ignored
    # signal stays ignored across exec: the driver would ignore its Ctrl-C. So it starts with
    # SIGINT's default disposition (Python then installs its own handler), whatever ours is.
    ours = signal.getsignal(signal.SIGINT)
    if ours is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.SIG_DFL)
    try:
        return subprocess.Popen(
            cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env={**os.environ}
        )
    finally:
        if ours is signal.SIG_IGN:
            signal.signal(signal.SIGINT, ours)


def _cpu_ticks(sid: int) -> dict[int, int]:
    """CPU time (user + system, in clock ticks) of each live process of session ``sid``."""
    out = {}
    for pid in _session(sid):
        try:
            with open(f"/proc/{pid}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        out[pid] = int(fields[11]) + int(fields[12])
    return out


def _idle(sid: int, least: int, timeout: float = 120) -> bool:
    """Wait until session ``sid`` has ``least`` processes and none of them used any CPU for half a
    second: the workers have finished starting (imports) and sleep inside their units. A fixed
    pause is not enough on a loaded machine, where a worker may still be importing."""

    def settled() -> bool:
        before = _cpu_ticks(sid)
        time.sleep(0.5)
        return len(before) >= least and _cpu_ticks(sid) == before

    return _wait_for(settled, timeout)


def _wait_for(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.2)
    return False


def _kill_and_check(driver: subprocess.Popen, sig: int, least: int, idle: bool = True) -> None:
    sid = driver.pid
    try:
        started = _wait_for(lambda: len(_session(sid)) >= least, timeout=120)
        if driver.poll() is not None:
            pytest.fail(f"the driver ended early: {driver.stderr.read().decode()[-2000:]}")
        assert started, f"the driver started {len(_session(sid))} processes, {least} expected"
        if idle:  # the workers are inside their units now
            assert _idle(sid, least)
        else:  # a Ray cluster's own processes never go idle
            time.sleep(1.0)
        before = _session(sid)
        os.kill(driver.pid, sig)
        driver.wait(timeout=30)
        left = {}
        gone = _wait_for(lambda: not left.update({"p": _session(sid)}) and not left["p"], timeout=10)
        assert gone, f"{len(left['p'])} of the driver's {len(before)} processes outlived it: {left['p']}"
    finally:
        for pid in _session(sid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_pool_workers_die_with_a_killed_driver(tmp_path, sig):
    # driver + 2 workers (+ the resource tracker): each worker sleeps in its unit for a minute
    driver = _start_driver(tmp_path, "--workers", "2")
    _kill_and_check(driver, sig, least=3)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_local_ray_cluster_dies_with_a_killed_driver(tmp_path):
    pytest.importorskip("ray")
    # driver + GCS + raylet + at least one worker
    driver = _start_driver(tmp_path, "--backend", "ray", "--workers", "2", count=2)
    _kill_and_check(driver, signal.SIGKILL, least=5, idle=False)


def test_ray_address_that_does_not_answer_fails_at_once_with_a_message(tmp_path, capsys):
    pytest.importorskip("ray")
    spec = tmp_path / "s.toml"
    spec.write_text(SLOW_PROBE.format(count=1))
    start = time.monotonic()
    code = main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--backend", "ray", "--address", "127.0.0.1:1"])
    err = capsys.readouterr().err
    assert code == 2 and time.monotonic() - start < 30
    assert "--address 127.0.0.1:1: no Ray cluster answers there" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_ray_join_that_hangs_times_out(monkeypatch):
    import threading

    from asrn.sweep import backends

    class HangingRay:
        def init(self, **kwargs):
            threading.Event().wait(60)

    monkeypatch.setattr(backends, "RAY_CONNECT_TIMEOUT", 0.5)
    with pytest.raises(backends.SweepDirError, match="did not answer within 0.5 s"):
        backends._ray_init(HangingRay(), "auto", 1)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_stops_the_sweep_at_once_and_ends_its_workers(tmp_path):
    # Without terminating them, the pool would wait for the running units (a minute each).
    driver = _start_driver(tmp_path, "--workers", "2")
    sid = driver.pid
    try:
        assert _wait_for(lambda: len(_session(sid)) >= 3, timeout=120)
        assert _idle(sid, 3)  # the workers sleep in their units (not still importing)
        start = time.monotonic()
        os.killpg(driver.pid, signal.SIGINT)  # as Ctrl-C does: the whole foreground group
        code = driver.wait(timeout=30)
        err = driver.stderr.read().decode()
        assert time.monotonic() - start < 15
        assert code == 130, err[-2000:]
        assert "interrupted" in err and "Traceback" not in err, err[-3000:]
        assert _wait_for(lambda: not _session(sid), timeout=10), _session(sid)
    finally:
        for pid in _session(sid):
            os.kill(pid, signal.SIGKILL)
