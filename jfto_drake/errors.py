"""Exceptions that name what was wrong and how to fix it."""
from __future__ import annotations


class JftoError(Exception):
    """Base class of the project's own errors (printed by the CLI without a traceback)."""


class DemoFormatError(JftoError, ValueError):
    """A demonstration set on disk or in memory is malformed.

    The message names the file, the demonstration and the field.
    """


class CheckpointError(JftoError, ValueError):
    """A saved model is missing, of an unknown format version, or of the wrong shape."""


class RecordingError(JftoError):
    """A recording directory is missing files or is malformed (the message names the file)."""


class PlanFormatError(JftoError):
    """A plan directory's plan.npz or report.json is missing, malformed or of a wrong shape."""
