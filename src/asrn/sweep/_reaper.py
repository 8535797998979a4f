"""A watchdog for the local Ray cluster a sweep driver starts: if the driver dies, by any signal,
the cluster's processes die with it.

Ray ties its head processes to the driver (the kernel kills them when it dies), but not the
processes they start in turn (the dashboard and runtime-environment agents, workers), which
then run on forever. This process, started by the driver with a pipe on its standard input,
keeps the list of processes started below the driver while the cluster runs (Linux ``/proc``).
When the pipe closes without the word ``done`` the driver has died: it kills every process on
the list that is still the same process (same start time), then exits. It ignores the signals a
terminal or a process group sends (SIGINT, SIGTERM, SIGHUP), so that it outlives the driver.

Run as ``python -m asrn.sweep._reaper DRIVER_PID``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

POLL_SECONDS = 0.2


def _children() -> dict[int, list[tuple[int, int]]]:
    """Parent pid -> [(pid, start time)] for every process."""
    kids: dict[int, list[tuple[int, int]]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as fh:
                rest = fh.read().rsplit(b")", 1)[1].split()
        except (OSError, IndexError):
            continue
        kids.setdefault(int(rest[1]), []).append((int(entry), int(rest[19])))
    return kids


def _below(roots: list[int], kids: dict[int, list[tuple[int, int]]]) -> dict[int, int]:
    out: dict[int, int] = {}
    stack = list(roots)
    while stack:
        for pid, start in kids.get(stack.pop(), ()):
            if pid not in out:
                out[pid] = start
                stack.append(pid)
    return out


def _start_time(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return int(fh.read().rsplit(b")", 1)[1].split()[19])
    except (OSError, IndexError, ValueError):
        return None


def watch(driver: int) -> int:
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)
    me = os.getpid()
    before = set(_below([driver], _children()))
    tracked: dict[int, int] = {}
    said: list[str] = []
    closed = threading.Event()

    def read() -> None:
        said.append(sys.stdin.readline().strip())
        closed.set()

    threading.Thread(target=read, daemon=True).start()
    while not closed.wait(POLL_SECONDS):
        found = _below([driver], _children())
        tracked.update({p: s for p, s in found.items() if p not in before and p != me})
    if said and said[0] == "done":
        return 0
    for _ in range(5):  # a process killed mid-fork may leave a child that appears a moment later
        tracked.update(_below(list(tracked), _children()))
        tracked.pop(me, None)
        for pid, start in tracked.items():
            if _start_time(pid) == start:
                try:
                    os.kill(pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
        time.sleep(POLL_SECONDS)
    return 0


def start() -> subprocess.Popen | None:
    """Start the watchdog for this process (Linux only; ``None`` elsewhere)."""
    if not sys.platform.startswith("linux") or not os.path.isdir("/proc/self"):
        return None
    return subprocess.Popen(
        [sys.executable, "-m", "asrn.sweep._reaper", str(os.getpid())],
        stdin=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        text=True,
    )


def stop(proc: subprocess.Popen | None) -> None:
    """Tell the watchdog the driver is closing the cluster itself, and wait for it."""
    if proc is None:
        return
    try:
        proc.stdin.write("done\n")
        proc.stdin.close()
    except OSError:
        pass
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        proc.kill()


if __name__ == "__main__":
    sys.exit(watch(int(sys.argv[1])))
