"""The one error hierarchy of sayhi.

Every error a user can cause is a :class:`SayhiError`, mixed with the built-in
exception it refines (as scikit-learn's ``NotFittedError(ValueError,
AttributeError)``), so callers can catch either. The CLI turns a
``SayhiError`` into a one-line message and a non-zero exit, never a traceback.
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
    "RobotError",
]


class SayhiError(Exception):
    """Base class of every error sayhi raises on purpose."""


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


class RobotError(SayhiError, ConnectionError):
    """The robot cannot be reached, refused a command, or dropped the connection."""
