"""vibopt: commission active vibration damping from measured FRFs.

The public API is re-exported here; see DESIGN.md for the parts.
"""

from __future__ import annotations

from .errors import (
    ConvergenceWarning,
    FileFormatError,
    InaccurateSolutionWarning,
    InputError,
    MissingDependencyError,
    SolverError,
    UnitError,
    VibOptError,
    VibOptWarning,
)
from .frf import FRF, average, find_peaks, mode_peaks, parse_unit
from .modal import ModalModel
from .status import Status

__version__ = "0.1.0"

__all__ = [
    "FRF",
    "ModalModel",
    "mode_peaks",
    "Status",
    "average",
    "find_peaks",
    "parse_unit",
    "VibOptError",
    "InputError",
    "UnitError",
    "FileFormatError",
    "MissingDependencyError",
    "SolverError",
    "VibOptWarning",
    "ConvergenceWarning",
    "InaccurateSolutionWarning",
    "__version__",
]
