"""The exception hierarchy: every user error is an ``SlpvError``; the CLI prints one line and
exits with code 2."""

from __future__ import annotations


class SlpvError(Exception):
    """Base of every error the user can cause and fix (bad file, bad config, bad data)."""


class ConfigError(SlpvError, ValueError):
    """The configuration does not match the schema or is inconsistent."""


class LogError(SlpvError, ValueError):
    """A log file cannot be read or its content cannot be used."""


class DataError(SlpvError, ValueError):
    """The data cannot support the analysis (too short, not exciting enough, ...)."""


class OutputError(SlpvError, OSError):
    """An output cannot be written (exists without --force, not writable)."""


class InfeasibleError(SlpvError, ValueError):
    """An LMI problem has no solution for the requested settings."""


class ClusterError(SlpvError, RuntimeError):
    """A Dask cluster cannot be started or reached (or Dask is not installed)."""
