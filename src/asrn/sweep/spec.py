"""Sweep specs: which experiment, its base parameters, a grid over any of them, the seeds.

A spec is a TOML file; it is data only (nothing in it is executed or imported beyond the
registered experiment it names)::

    experiment = "bandit"          # a name from asrn.experiments.registry
    name = "fig5-small"            # optional
    description = "..."            # optional
    seeds = [0, 1, 2]              # or: seeds = { start = 0, count = 20 }
    seeding = "common"             # optional: "common" (default) or "independent"

    [params]                       # base parameters, over the experiment's defaults
    agents = 50
    pulls = 10000

    [grid]                         # the cartesian product of these; first key varies slowest
    sigma_left = [0.0, 2.0, 4.0]
    sigma_right = { start = 0.0, stop = 19.6, num = 50 }   # inclusive linspace

Every field is checked before anything runs: an unknown top-level key, experiment or parameter,
a value of the wrong type, an empty grid axis, a parameter both fixed and varied, duplicate
seeds, a seed outside ``[0, 2**63)``, and any cell the experiment's parameters class refuses
raise :class:`ValueError` naming the field. The number of units (cells times seeds) is counted
from the spec's numbers before any list is built: more than ``max_units`` (default
:data:`MAX_UNITS`, ``asrn sweep --max-units``) is refused, naming the fields that multiply up.

Seeding: with ``"common"`` a unit gets its seed as it is, so the cells of one seed share their
random numbers (common random numbers, which sharpen comparisons between cells), and a unit is
reproduced outside the sweep by calling the experiment with that seed. With ``"independent"``
the unit's :class:`~numpy.random.SeedSequence` also carries a digest of the cell's parameters,
giving every cell its own streams. Either way a unit's randomness depends only on the spec, the
cell and the seed, never on which worker runs it or when.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import stat
import sys
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from asrn._validate import SEED_LIMIT, check_seed
from asrn.experiments.registry import Experiment, get_experiment

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SEEDINGS = ("common", "independent")
TOP_LEVEL = ("experiment", "name", "description", "seeds", "seeding", "params", "grid")
RESERVED_COLUMNS = ("unit", "cell", "seed", "status", "error")
"""Columns every results table has; no parameter or result may take these names."""
MAX_LINSPACE = 100_000
MAX_UNITS = 100_000
"""Default limit on a sweep's units (cells x seeds): a spec of a few lines can name 10^15 of them."""
MAX_SPEC_BYTES = 4 * 1024 * 1024


@dataclass(frozen=True)
class Unit:
    """One (cell, seed) pair: the unit of work a sweep schedules and records."""

    index: int
    """Position in the canonical order (cells in grid order, seeds in spec order within a cell)."""
    cell: int
    seed: int
    uid: str
    """Stable name, also the stem of its result file."""
    params: dict[str, Any]
    """The full parameters of the run (defaults, then ``[params]``, then the cell's values)."""
    spawn_key: tuple[int, ...]
    """SeedSequence spawn key: empty with ``seeding = "common"``."""

    def seed_sequence(self) -> np.random.SeedSequence:
        return np.random.SeedSequence(self.seed, spawn_key=self.spawn_key)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec. :meth:`to_dict` is its canonical, JSON-able form."""

    experiment: str
    name: str
    description: str
    params: dict[str, Any]
    grid: dict[str, list[Any]]
    seeds: list[int]
    seeding: str = "common"
    entry: Experiment | None = field(default=None, compare=False, repr=False)
    """The registered experiment named by :attr:`experiment`, looked up once (when the spec is
    parsed, or here when it was built directly) and carried by the spec from then on."""

    def __post_init__(self) -> None:
        if self.entry is None:
            object.__setattr__(self, "entry", get_experiment(self.experiment))
        elif self.entry.name != self.experiment:
            raise ValueError(f"entry is the experiment {self.entry.name!r}, not {self.experiment!r}")

    @property
    def exp(self) -> Experiment:
        """The registered experiment (:attr:`entry`, never ``None`` after construction)."""
        assert self.entry is not None
        return self.entry

    def to_dict(self) -> dict[str, Any]:
        return {
            "experiment": self.experiment,
            "name": self.name,
            "description": self.description,
            "params": dict(self.params),
            "grid": {k: list(v) for k, v in self.grid.items()},
            "seeds": list(self.seeds),
            "seeding": self.seeding,
        }

    def digest(self) -> str:
        """SHA-256 of the canonical JSON form: equal digests, equal sweeps."""
        return hashlib.sha256(canonical_json(self.to_dict()).encode()).hexdigest()

    @property
    def n_cells(self) -> int:
        n = 1
        for values in self.grid.values():
            n *= len(values)
        return n

    def cells(self) -> list[dict[str, Any]]:
        """The grid's cells in canonical order (the first grid key varies slowest)."""
        keys = list(self.grid)
        return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(self.grid[k] for k in keys))]

    def units(self) -> list[Unit]:
        """All units in canonical order."""
        base = {**self.exp.defaults(), **self.params}
        width = len(str(max(self.n_cells - 1, 0)))
        out = []
        for c, cell in enumerate(self.cells()):
            params = {**base, **cell}
            key = _cell_key(params) if self.seeding == "independent" else ()
            for seed in self.seeds:
                out.append(Unit(len(out), c, seed, f"c{c:0{width}d}-s{seed}", params, key))
        return out


def canonical_json(data: Any) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _cell_key(params: dict[str, Any]) -> tuple[int, ...]:
    # A digest of the parameter values (not the cell's position), so that adding grid values
    # leaves the existing cells' random streams unchanged.
    digest = hashlib.sha256(canonical_json(params).encode()).digest()
    return tuple(int.from_bytes(digest[i : i + 4], "little") for i in range(0, 16, 4))


# --------------------------------------------------------------------------------------------
# Parsing and validation
# --------------------------------------------------------------------------------------------


def load_spec(path: str | os.PathLike[str], max_units: int = MAX_UNITS) -> SweepSpec:
    """Read and validate a TOML spec file (UTF-8 text of at most 4 MiB)."""
    shown = repr(os.fspath(path))
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):  # a FIFO would block, a device never end
            raise ValueError(f"spec {shown} is not a regular file")
        with open(path, "rb") as fh:
            raw = fh.read(MAX_SPEC_BYTES + 1)
    except OSError as err:
        raise ValueError(f"cannot read spec {shown}: {err.strerror or err}") from None
    if len(raw) > MAX_SPEC_BYTES:
        raise ValueError(f"spec {shown} is larger than {MAX_SPEC_BYTES // (1024 * 1024)} MiB; a spec is a few lines")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(f"spec {shown} is not UTF-8 text (byte {err.start}); is it a binary file?") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"spec {shown} is not valid TOML: {err}") from None
    except RecursionError:
        raise ValueError(f"spec {shown} is nested too deeply") from None
    return parse_spec(data, max_units=max_units)


def parse_spec(data: dict[str, Any], max_units: int = MAX_UNITS) -> SweepSpec:
    """Validate a spec given as a dict (parsed TOML, or a manifest's copy)."""
    if not isinstance(data, dict):
        raise ValueError(f"spec must be a table, got {type(data).__name__}")
    unknown = [k for k in data if k not in TOP_LEVEL]
    if unknown:
        raise ValueError(f"{unknown[0]}: unknown spec field (known: {', '.join(TOP_LEVEL)})")
    if "experiment" not in data:
        raise ValueError("experiment: missing (the name of a registered experiment)")
    name = data["experiment"]
    if not isinstance(name, str):
        raise ValueError(f"experiment: must be a string, got {_short(name)}")
    try:
        exp = get_experiment(name)
    except ValueError as err:
        raise ValueError(f"experiment: {err}") from err
    types = exp.param_types()

    title = _string(data, "name", default="")
    description = _string(data, "description", default="")
    seeding = data.get("seeding", "common")
    if seeding not in SEEDINGS:
        raise ValueError(f"seeding: must be one of {', '.join(map(repr, SEEDINGS))}, got {_short(seeding)}")
    grid_in = _table(data, "grid")
    _check_size(data.get("seeds"), grid_in, max_units)
    seeds = _seeds(data.get("seeds"))
    if exp.seed_limit is not None and seeding == "common" and max(seeds) >= exp.seed_limit:
        limit = exp.seed_limit
        shown = f"2**{limit.bit_length() - 1}" if limit & (limit - 1) == 0 else str(limit)
        raise ValueError(f"seeds: experiment {name!r} takes seeds in [0, {shown}) (seeding 'common'), got {max(seeds)}")

    params_in = _table(data, "params")
    params = {}
    for key, value in params_in.items():
        params[key] = _typed(exp, types, f"params.{key}", key, value)

    grid: dict[str, list[Any]] = {}
    for key, spec in grid_in.items():
        field = f"grid.{key}"
        if key in params:
            raise ValueError(f"{field}: parameter is also fixed in [params]; give it in one place")
        values = _grid_values(field, spec)
        typed = [_typed(exp, types, field, key, v) for v in values]
        if len(set(map(canonical_json, typed))) != len(typed):
            raise ValueError(f"{field}: duplicate values in {_short(typed)}")
        grid[key] = typed

    spec = SweepSpec(name, title, description, params, grid, seeds, seeding, entry=exp)
    _check_cells(exp, spec)
    return spec


def _string(data: dict[str, Any], key: str, default: str) -> str:
    value = data.get(key, default)
    if not isinstance(value, str):
        raise ValueError(f"{key}: must be a string, got {_short(value)}")
    return value


def _table(data: dict[str, Any], key: str) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ValueError(f"{key}: must be a table, got {_short(value)}")
    return value


def _check_size(seeds: Any, grid: dict[str, Any], max_units: int) -> None:
    """Refuse more than ``max_units`` units, counted from the spec's numbers alone."""
    factors = []
    if isinstance(seeds, dict) and _is_int(seeds.get("count")):
        factors.append(("seeds.count", seeds["count"]))
    elif isinstance(seeds, list):
        factors.append(("seeds", len(seeds)))
    for key, axis in grid.items():
        if isinstance(axis, dict) and _is_int(axis.get("num")):
            factors.append((f"grid.{key}.num", axis["num"]))
        elif isinstance(axis, list):
            factors.append((f"grid.{key}", len(axis)))
    total = 1
    for _, n in factors:
        total *= max(int(n), 0)
    if total > max_units:
        parts = " x ".join(f"{name} ({n})" for name, n in factors if n != 1)
        raise ValueError(f"{parts} = {total} units, more than the limit of {max_units} (raise it with --max-units N)")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _seeds(value: Any) -> list[int]:
    if value is None:
        raise ValueError("seeds: missing (a list of non-negative integers, or { start = 0, count = N })")
    if isinstance(value, dict):
        extra = set(value) - {"start", "count"}
        if extra or "count" not in value:
            raise ValueError(f"seeds: a table takes 'count' and optionally 'start', got keys {sorted(value)}")
        start, count = value.get("start", 0), value["count"]
        for k, v in (("start", start), ("count", count)):
            if isinstance(v, bool) or not isinstance(v, int) or v < (1 if k == "count" else 0):
                raise ValueError(f"seeds.{k}: must be an integer >= {1 if k == 'count' else 0}, got {_short(v)}")
        if start + count > SEED_LIMIT:
            raise ValueError(
                f"seeds: start + count must be at most 2**63 (seeds are in [0, 2**63)), got {start + count}"
            )
        return list(range(start, start + count))
    if not isinstance(value, list):
        raise ValueError(f"seeds: must be a list of non-negative integers or a table, got {_short(value)}")
    if not value:
        raise ValueError("seeds: empty; give at least one seed")
    for s in value:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise ValueError(f"seeds: every seed must be a non-negative integer, got {_short(s)}")
        check_seed(s, "seeds: every seed")
    if len(set(value)) != len(value):
        raise ValueError(f"seeds: duplicate seeds in {_short(value)}")
    return list(value)


def _grid_values(field: str, spec: Any) -> list[Any]:
    if isinstance(spec, dict):
        if set(spec) != {"start", "stop", "num"}:
            raise ValueError(f"{field}: a range table takes exactly start, stop, num; got keys {sorted(spec)}")
        num = spec["num"]
        if isinstance(num, bool) or not isinstance(num, int) or not 1 <= num <= MAX_LINSPACE:
            raise ValueError(f"{field}.num: must be an integer in [1, {MAX_LINSPACE}], got {_short(num)}")
        for k in ("start", "stop"):
            if isinstance(spec[k], bool) or not isinstance(spec[k], int | float):
                raise ValueError(f"{field}.{k}: must be a number, got {_short(spec[k])}")
            if not np.isfinite(float(spec[k])):
                raise ValueError(f"{field}.{k}: must be finite, got {_short(spec[k])}")
        pts = np.linspace(spec["start"], spec["stop"], num)
        # Rounded so that 0.2 * 3 reads 0.6 in the table, not 0.6000000000000001.
        values: list[Any] = [round(float(p), 10) for p in pts]
        if all(isinstance(spec[k], int) for k in ("start", "stop")) and all(float(v).is_integer() for v in values):
            values = [int(v) for v in values]
        return values
    if not isinstance(spec, list):
        raise ValueError(f"{field}: must be a list of values or {{ start, stop, num }}, got {_short(spec)}")
    if not spec:
        raise ValueError(f"{field}: empty grid axis; give at least one value")
    return spec


def _typed(exp: Experiment, types: dict[str, type], field: str, key: str, value: Any) -> Any:
    if key not in types:
        raise ValueError(f"{field}: unknown parameter of experiment {exp.name!r} (known: {', '.join(types)})")
    tp = types[key]
    ok = isinstance(value, tp) and not (tp is int and isinstance(value, bool))
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        value, ok = float(value), True
    if not ok:
        raise ValueError(f"{field}: must be of type {tp.__name__}, got {_short(value)} ({type(value).__name__})")
    if tp is float and not np.isfinite(value):
        raise ValueError(f"{field}: must be finite, got {_short(value)}")
    if tp is int and not -(2**63) <= value < 2**63:
        raise ValueError(f"{field}: must be a 64-bit integer, got {_short(value)}")
    return value


def _check_cells(exp: Experiment, spec: SweepSpec) -> None:
    # Construct every cell's parameters now, so that a bad combination (calibration < n_bins,
    # say) stops the sweep before its first unit instead of failing units one by one.
    base = {**exp.defaults(), **spec.params}
    for key in (*spec.params, *spec.grid):
        if key in RESERVED_COLUMNS:
            raise ValueError(f"params.{key}: the name is reserved for a results column")
    for cell in spec.cells():
        try:
            exp.make_params({**base, **cell})
        except (ValueError, TypeError) as err:
            where = ", ".join(f"{k}={_short(v)}" for k, v in cell.items()) or "base parameters"
            raise ValueError(f"params: invalid in cell ({where}): {err}") from err


def describe_changes(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """Human-readable differences between two canonical spec dicts (empty when equal)."""
    changes = []
    for key in ("experiment", "name", "description", "seeding"):
        if old.get(key) != new.get(key):
            changes.append(f"{key}: {_short(old.get(key))} -> {_short(new.get(key))}")
    for section in ("params", "grid"):
        a, b = old.get(section, {}), new.get(section, {})
        for k in a:
            if k not in b:
                changes.append(f"{section}.{k}: removed (was {_short(a[k])})")
            elif a[k] != b[k]:
                changes.append(f"{section}.{k}: {_short(a[k])} -> {_short(b[k])}")
        for k in b:
            if k not in a:
                changes.append(f"{section}.{k}: added ({_short(b[k])})")
    sa, sb = old.get("seeds", []), new.get("seeds", [])
    if sa != sb:
        added = [s for s in sb if s not in sa]
        removed = [s for s in sa if s not in sb]
        parts = []
        if added:
            parts.append(f"added {_short(added)}")
        if removed:
            parts.append(f"removed {_short(removed)}")
        changes.append("seeds: " + (", ".join(parts) if parts else "reordered"))
    return changes


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
