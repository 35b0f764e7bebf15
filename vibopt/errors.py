"""Exception and warning classes of vibopt.

Every error vibopt raises on purpose derives from :class:`VibOptError`; the
specific errors also derive from the matching built-in so that both
``except vibopt.InputError`` and ``except ValueError`` work.
"""

from __future__ import annotations

__all__ = [
    "VibOptError",
    "InputError",
    "UnitError",
    "FileFormatError",
    "MissingDependencyError",
    "SolverError",
    "VibOptWarning",
    "ConvergenceWarning",
    "InaccurateSolutionWarning",
]


class VibOptError(Exception):
    """Base class of every error raised by vibopt."""


class InputError(VibOptError, ValueError):
    """An argument or a file's content is invalid; the message says what and how to fix it."""


class UnitError(InputError):
    """A unit string is unknown, or two quantities have incompatible units."""


class FileFormatError(InputError):
    """A file cannot be read; the message names the file and, where known, the line."""


class MissingDependencyError(VibOptError, ImportError):
    """An optional dependency is missing; the message names the extra to install."""


class SolverError(VibOptError, RuntimeError):
    """A numerical backend broke (not a planned failure such as infeasibility)."""


class VibOptWarning(UserWarning):
    """Base class of every warning issued by vibopt."""


class ConvergenceWarning(VibOptWarning):
    """An iterative method stopped before meeting its tolerance."""


class InaccurateSolutionWarning(VibOptWarning):
    """A solver returned a solution it flags as inaccurate."""
