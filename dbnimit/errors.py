"""The error hierarchy: every error dbnimit raises on bad input is a DbnimitError.

Messages name the file (when there is one), the field and what was expected, so a user can act
on them without reading a traceback.
"""

from __future__ import annotations


class DbnimitError(Exception):
    """Base class of every error raised by dbnimit on bad input or impossible requests."""


class ConfigError(DbnimitError, ValueError):
    """A task file, option or argument is malformed (names the file and the key)."""


class DataError(DbnimitError, ValueError):
    """A demonstration, skill or other data file is malformed, corrupted or of an unknown version."""


class RobotModelError(DbnimitError, ValueError):
    """A robot name is unknown or a URDF is malformed or not a serial chain."""


class SceneError(DbnimitError, ValueError):
    """A scene does not fit the skill or the robot (unknown object, obstacle enclosing the start, ...)."""


class InferenceError(DbnimitError, RuntimeError):
    """An inference engine could not solve a problem (names the engine, the variable, and what to try)."""


def engine_failure(engine: str, error: RuntimeError) -> "InferenceError":
    """gtsam's RuntimeError (e.g. an indeterminate linear system) as an InferenceError a user can act on."""
    lines = [line.strip() for line in str(error).strip().splitlines() if line.strip()]
    what = " ".join(lines[:2]) if lines else type(error).__name__
    return InferenceError(f"{engine}: {what} (the problem is under-constrained or too poorly conditioned for this "
                          "engine; reproduction.solver: numpy damps every step and may solve it)")


def key_text(key: object) -> str:
    """A key as an error message shows it: plain when printable, else quoted (newlines, spaces, non-strings)."""
    if isinstance(key, str) and key and key.isprintable() and key.strip() == key:
        return key
    return repr(key)


def where(source: str | None, field: str) -> str:
    """Format the location part of an error message: ``'file.yaml: relations[0].frame'``."""
    return f"{source}: {field}" if source else field


class PathError(DbnimitError, ValueError):
    """An input or output path is of the wrong kind (a directory for a file, an existing file for a
    folder), not writable, or would mix new results with an earlier run's."""
