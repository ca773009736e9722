"""Errors shared by the library and the command line: bad input, reported as one line (the CLI
exits with status 2 on them), and the exit statuses."""

from __future__ import annotations

EXIT_USAGE = 2
"""Exit status for bad input (an option, a file, a value)."""
EXIT_INTERRUPTED = 130
"""Exit status when Ctrl-C stopped the work (128 + SIGINT)."""
EXIT_RUNS_FAILED = 3
"""Exit status of a sweep that finished with one or more failed runs."""


class UsageError(Exception):
    """Bad input from the user: printed as one line."""


class ConfigError(ValueError):
    """A configuration problem, as one line: ``file: dotted.key: reason``."""


class DivergedError(ConfigError):
    """A run whose state went non-finite (or absurdly large) part way: the configuration
    validated, but its robot, gains and rates make an unstable loop. One line; the rows up to
    it stay on disk."""
