"""Domain errors of the planner, one small tree the service maps to problem responses.

PlannerError                  any refusal of the planner; ``.subject`` names the object
├── InvalidBuildingError      the building breaks a rule pydantic cannot see alone
├── InvalidMissionError       a pose outside its floor, in an obstacle, on an unknown level
├── NoPathError               two poses of one floor are not connected on its GVD
├── NoFeasiblePlanError       no exit plan joins the start level to the goal level
└── SearchTooLargeError       the exact search over exit plans passed its work limit
"""

from __future__ import annotations


class PlannerError(Exception):
    """A planning request the planner refuses, with the offending object named in ``subject``."""

    def __init__(self, message: str, *, subject: str | None = None) -> None:
        super().__init__(message)
        self.subject = subject


class InvalidBuildingError(PlannerError):
    """The building is malformed in a way that needs geometry to see."""


class InvalidMissionError(PlannerError):
    """A start, goal or stop cannot be used: unknown level, outside the floor, inside an obstacle."""


class NoPathError(PlannerError):
    """Two poses on one floor are not connected through free space on the floor's GVD."""


class NoFeasiblePlanError(PlannerError):
    """No exit plan connects the start to the goal; ``reasons`` lists why each candidate failed."""

    def __init__(self, message: str, *, subject: str | None = None, reasons: list[str] | None = None) -> None:
        super().__init__(message, subject=subject)
        self.reasons = reasons or []


class SearchTooLargeError(PlannerError):
    """The exact Pareto search over exit plans passed its work limit: too many plans stayed undominated."""
