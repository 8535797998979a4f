"""Deprecated alias of :mod:`asrn.experiments.drive.report` (the drive's analysis), kept so that
scripts written against it still run; importing it warns once."""

import warnings

from asrn.experiments.drive.report import (  # noqa: F401
    REPORT_FILES,
    markdown_table,
    print_summary,
    read_runs,
    summarise,
    write_report,
)

warnings.warn(
    "asrn.experiments.drive_report moved to asrn.experiments.drive.report; import it from there",
    DeprecationWarning,
    stacklevel=2,
)

__all__ = ["markdown_table", "print_summary", "read_runs", "summarise", "write_report"]
