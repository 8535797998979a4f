"""Sweeps: a grid of settings times many seeds, run resumably on a process pool or Ray.

- :mod:`asrn.sweep.spec`: the plan: the TOML spec, validated before anything runs, and its units;
- :mod:`asrn.sweep.store`: the sweep directory, its manifest, the unit records and their digests;
- :mod:`asrn.sweep.table`: the results table;
- :mod:`asrn.sweep.backends`: where units run (a process pool, Ray) and the memory check of a pool;
- :mod:`asrn.sweep.runner`: :func:`run_sweep`, the loop that ties them together;
- :mod:`asrn.sweep.report`: per-cell statistics over seeds, figures and the report.
"""

from asrn.sweep.runner import SweepSummary, run_sweep
from asrn.sweep.spec import SweepSpec, Unit, load_spec, parse_spec
from asrn.sweep.store import SweepDirError, read_manifest
from asrn.sweep.table import read_results

__all__ = [
    "SweepDirError",
    "SweepSpec",
    "SweepSummary",
    "Unit",
    "load_spec",
    "parse_spec",
    "read_manifest",
    "read_results",
    "run_sweep",
]
