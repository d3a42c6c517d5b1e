"""Exception hierarchy of planecal.

Every error raised for bad user input or an unsolvable problem is a :class:`PlanecalError`.
Each carries a message naming the problem and, where one exists, a ``hint`` naming the fix.
The CLI prints ``error: <message>`` and ``hint: <hint>`` and exits non-zero; it never shows a
traceback for these.
"""

from __future__ import annotations

__all__ = [
    "PlanecalError",
    "InputError",
    "FileFormatError",
    "DetectionError",
    "DegenerateGeometryError",
    "CriticalMotionError",
    "ConvergenceError",
    "OutputExistsError",
    "OutputError",
]


class PlanecalError(Exception):
    """Base class of all planecal errors.

    Parameters
    ----------
    message
        What is wrong, naming the offending input.
    hint
        How to fix it (optional).
    """

    exit_code = 2

    def __init__(self, message: str, hint: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.hint = hint

    def __str__(self) -> str:
        if self.hint:
            return f"{self.message}\nhint: {self.hint}"
        return self.message


class InputError(PlanecalError, ValueError):
    """An argument or data value is invalid (wrong shape, NaN, too few views, ...)."""


class FileFormatError(InputError):
    """A file could not be read: corrupt, wrong format, unsupported version, bad field."""


class DetectionError(PlanecalError):
    """The calibration target could not be found in enough images."""


class DegenerateGeometryError(PlanecalError):
    """The views do not determine the requested parameters (degenerate configuration)."""


class CriticalMotionError(DegenerateGeometryError):
    """A critical motion sequence: the principal point is not observable from these views.

    Attributes
    ----------
    views
        Names of the views whose principal lines coincide or are parallel.
    """

    def __init__(self, message: str, views: list[str], hint: str | None = None) -> None:
        super().__init__(message, hint)
        self.views = list(views)


class ConvergenceError(PlanecalError):
    """The optimisation did not converge or its normal equations are singular."""

    exit_code = 3


class OutputExistsError(PlanecalError):
    """The output file exists and overwriting was not requested."""


class OutputError(InputError):
    """An output path that cannot be written: a folder, a device, FIFO or socket, a missing or
    unwritable folder, an empty path, the same file as another output or an input."""
