"""Errors of the experiments package.

::

    ExperimentError
    └── ConfigError        an invalid configuration or command-line value
"""

from __future__ import annotations


class ExperimentError(Exception):
    """Base class of every experiments error."""


class ConfigError(ExperimentError):
    """A configuration or command-line value was refused; the message names the field."""
