"""The one error hierarchy of sayhi.

Every error a user can cause is a :class:`SayhiError`, mixed with the built-in
exception it refines (as scikit-learn's ``NotFittedError(ValueError,
AttributeError)``), so callers can catch either. The CLI turns a
``SayhiError`` into a one-line message and its :attr:`~SayhiError.exit_code`,
never a traceback: 2 for the user's mistakes (bad input, bad options), 1 for a
:class:`RuntimeFailure` (a robot, the network or a database that fails while
the input was fine; trying again later may work).
"""

from __future__ import annotations

__all__ = [
    "SayhiError",
    "SchemaError",
    "DatasetError",
    "ModelError",
    "NotFittedError",
    "AnnotationError",
    "VideoError",
    "ConfigError",
    "RuntimeFailure",
    "RobotError",
    "NetworkError",
    "DatabaseError",
]


class SayhiError(Exception):
    """Base class of every error sayhi raises on purpose.

    ``exit_code`` is the status ``sayhi`` exits with: 2, the input or the
    options are wrong (what the user can fix by changing the command).
    """

    exit_code = 2


class SchemaError(SayhiError, ValueError):
    """A table or a model does not follow the feature schema."""


class DatasetError(SayhiError, ValueError):
    """A dataset folder is missing, corrupt or inconsistent."""


class ModelError(SayhiError, ValueError):
    """A model folder cannot be loaded or does not fit the data."""


class NotFittedError(SayhiError, ValueError):
    """An estimator was used before ``fit``."""


class AnnotationError(SayhiError, ValueError):
    """An annotation file cannot be read or does not fit its video."""


class VideoError(SayhiError, OSError):
    """A video or image cannot be opened or decoded."""


class ConfigError(SayhiError, ValueError):
    """A configuration value or command-line option is invalid."""


class RuntimeFailure(SayhiError):
    """Something sayhi depends on failed while running, not the user's input: exit 1."""

    exit_code = 1


class RobotError(RuntimeFailure, ConnectionError):
    """The robot cannot be reached, refused a command, or dropped the connection."""


class NetworkError(RuntimeFailure, ConnectionError):
    """A server (a download, the back-end, the LLM) cannot be reached or broke off."""


class DatabaseError(RuntimeFailure, ConnectionError):
    """The database cannot be reached (its URL was well-formed)."""
