"""The errors a job reports in one line (``error: ...`` on stderr) and the exit status of each.

:func:`experiments.cli.job_main` turns any of them into that line and its status; nothing else
in the jobs prints an error or exits.
"""

from __future__ import annotations


class JobError(Exception):
    """An error a job reports in one line; ``exit_status`` is the process's exit status."""

    exit_status = 2


class UsageError(JobError):
    """Bad command-line or file input, found before any work (exit status 2)."""


class DataError(JobError):
    """Data that is missing or cannot be read (exit status 1)."""

    exit_status = 1
