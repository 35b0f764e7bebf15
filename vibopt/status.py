"""Solver and result status shared by every vibopt result."""

from __future__ import annotations

import enum

__all__ = ["Status"]


class Status(str, enum.Enum):
    """Outcome of a solver or check.

    Failures a caller can plan for (infeasible, uncertified) are statuses on
    a result, not exceptions.
    """

    OPTIMAL = "optimal"
    SUBOPTIMAL = "suboptimal"
    INFEASIBLE = "infeasible"
    UNCERTIFIED = "uncertified"
    FAILED = "failed"

    @property
    def ok(self) -> bool:
        """True for :attr:`OPTIMAL` and :attr:`SUBOPTIMAL`."""
        return self in (Status.OPTIMAL, Status.SUBOPTIMAL)
