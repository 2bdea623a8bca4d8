"""Errors of the experiments package.

::

    DecoynetError (comms.errors)
    └── ExperimentError
            ├── ConfigError    an invalid configuration or command-line value
        └── TraceError     a file that is not a readable trace of the run's world
"""

from __future__ import annotations

from comms.errors import DecoynetError


class ExperimentError(DecoynetError):
    """Base class of every experiments error."""


class TraceError(ExperimentError, ValueError):
    """A trace file that cannot be read as this world's (the message names the file)."""


class ConfigError(ExperimentError):
    """A configuration or command-line value was refused; the message names the field."""
