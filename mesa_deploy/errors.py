"""One exception family per subsystem, all under :class:`MesaError`.

Pure code raises; the CLI catches :class:`MesaError` once and prints the message without a
traceback (a user mistake is not a crash). Messages name the file, field and value involved.
"""

from __future__ import annotations


class MesaError(Exception):
    """Base of every error the CLI reports as a user-facing message."""


class ConfigError(MesaError, ValueError):
    """A config/scenario file or argument has an unknown key, a wrong type or a bad value."""


class ScenarioError(ConfigError):
    """A scenario cannot be built (unknown name, humans that do not fit, ...)."""


class CheckpointError(MesaError):
    """A checkpoint file is missing, corrupt, truncated or does not match the requested policy."""


class MapError(ConfigError):
    """A map_server map (YAML or image) is invalid."""


class TrainingError(MesaError):
    """Training cannot go on (a non-finite loss or weights: diverged); nothing more is saved."""


class PlanningError(MesaError):
    """The global planner cannot produce a path."""


class CodecError(MesaError):
    """A bus payload cannot be encoded or decoded (bad CDR bytes, unknown type, out-of-range field)."""
