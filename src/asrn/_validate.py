"""Argument checks shared by every public entry point.

Each check raises :class:`ValueError` naming the parameter and the range it accepts, so a bad
setting fails at construction time instead of surfacing later as a numpy traceback or a NaN.
"""

from __future__ import annotations

import numbers
import os
from typing import Any

import numpy as np


def check_int(name: str, value: Any, minimum: int = 0, strict: bool = False) -> int:
    """Return ``value`` as an ``int`` >= ``minimum``, or raise naming ``name``.

    A float with an integer value (``1e3``) is accepted and converted unless ``strict``: a
    frozen dataclass that stores its fields as given must refuse it, or it would keep the float.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if (
            not strict
            and isinstance(value, numbers.Real)
            and np.isfinite(float(value))
            and float(value).is_integer()
            and not isinstance(value, bool)
        ):
            value = int(value)
        else:
            raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    value = int(value)
    if value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value}")
    return value


def check_real(
    name: str,
    value: Any,
    low: float = -np.inf,
    high: float = np.inf,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """Return ``value`` as a finite ``float`` inside the stated interval, or raise naming ``name``.

    The message states the interval the way a reader takes it: ``in [0, 1)`` when both bounds are
    finite, ``a finite real number >= 0`` when one is infinite (never ``[0, inf]``).
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be {_interval(low, high, low_open, high_open)}, got {value!r}")
    value = float(value)
    too_low = value <= low if low_open else value < low
    too_high = value >= high if high_open else value > high
    if not np.isfinite(value) or too_low or too_high:
        raise ValueError(f"{name} must be {_interval(low, high, low_open, high_open)}, got {value!r}")
    return value


def _interval(low: float, high: float, low_open: bool, high_open: bool) -> str:
    bounded_low, bounded_high = np.isfinite(low), np.isfinite(high)
    if bounded_low and bounded_high:
        return f"a real number in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    limits = []
    if bounded_low:
        limits.append(f"{'>' if low_open else '>='} {low:g}")
    if bounded_high:
        limits.append(f"{'<' if high_open else '<='} {high:g}")
    return " ".join(["a finite real number", *limits])


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    """Return ``value`` if it is one of ``choices``, or raise naming ``name``."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def check_finite_array(name: str, value: Any) -> np.ndarray:
    """Return ``value`` as a float64 array, or raise if any entry is NaN or infinite."""
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise ValueError(f"{name} must be finite, got {bad} non-finite value(s)")
    return arr


SEED_LIMIT = 2**63
"""Seeds are integers in ``[0, 2**63)``: what a signed 64-bit integer, a file name and every
``SeedSequence`` take; deep experiments derive the 32-bit seed SB3 needs from it."""


def check_seed(value: Any, name: str = "seed") -> int:
    """Return ``value`` as a seed in ``[0, 2**63)``, or raise naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not 0 <= int(value) < SEED_LIMIT:
        shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
        raise ValueError(f"{name} must be an integer in [0, 2**63), got {shown}")
    return int(value)


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (``MemAvailable`` on Linux), or ``None``.

    Elsewhere, physical memory from ``sysconf``; ``None`` when nothing can tell.
    """
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def format_bytes(n: float) -> str:
    """``n`` bytes in binary units, e.g. ``14.6 TiB``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} EiB"  # pragma: no cover


ALWAYS_AVAILABLE = 64 * 2**20
"""Bytes that :func:`check_memory` takes as free on any machine that runs Python: 64 MiB."""


def check_memory(needed: float, what: str, fraction: float = 0.9) -> None:
    """Refuse a run that would need more than ``fraction`` of the available memory.

    ``needed`` is an estimate in bytes made before allocating (array sizes times item sizes);
    ``what`` names the run and the settings that make it that big. Raises :class:`ValueError`
    saying how much is needed and how much there is, so that a run that cannot fit stops at once
    instead of after a partial allocation or deep in swap. Estimates under
    :data:`ALWAYS_AVAILABLE` pass without reading the system's figures (a small simulation is
    called in loops: the read would cost more than the run).
    """
    if needed < ALWAYS_AVAILABLE:
        return
    available = available_memory()
    if available is None:
        return
    if needed > fraction * available:
        raise ValueError(
            f"{what} needs about {format_bytes(needed)} of memory, but {format_bytes(available)} is available"
        )


def check_finite_outcome(what: str, q: np.ndarray, *others: np.ndarray | None, asrn: bool = False) -> None:
    """Refuse a run whose numbers left the float range: a NaN or infinite Q (one per agent, the
    last axis its arms) or any other result array, instead of reporting NaN as a result.

    Both bandit engines call it on their results, so a run fails on both or on neither.
    """
    finite = np.isfinite(q).all(axis=-1)
    if finite.all() and all(x is None or np.isfinite(x).all() for x in others):
        return
    hint = " (with ASRN: the calibration rewards' variance overflows once they exceed about 1e154)" if asrn else ""
    raise ValueError(
        f"{what}: {int(finite.size - finite.sum())} of {finite.size} agent(s) end with a non-finite Q or loss: "
        f"the rewards, or the values learned from them, overflow the float range{hint}"
    )
