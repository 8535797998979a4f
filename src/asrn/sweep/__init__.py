"""Sweeps: a grid of settings times many seeds, run resumably on a process pool or Ray.

- :mod:`asrn.sweep.spec`: the TOML spec, validated before anything runs;
- :mod:`asrn.sweep.runner`: units of work, the sweep directory, backends, the results table;
- :mod:`asrn.sweep.report`: per-cell statistics over seeds, figures and the report.
"""

from asrn.sweep.runner import SweepDirError, SweepSummary, read_manifest, read_results, run_sweep
from asrn.sweep.spec import SweepSpec, Unit, load_spec, parse_spec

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
