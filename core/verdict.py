"""The outcome of screening a trial: one result per criterion and an overall verdict."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CriterionResult:
    """One criterion on one trial.

    Attributes
    ----------
    name : str
        Stable identifier, e.g. ``"max_abs_dx"`` or ``"dx_oscillates"``.
    value : float
        What was measured, in the unit given in ``unit`` (m, deg, or a dimensionless
        shape score).
    limit : str
        The limit as a human-readable interval, e.g. ``"0.5..7"`` or ``"<= 0.1"``.
    passed : bool
    unit : str
    description : str
    """

    name: str
    value: float
    limit: str
    passed: bool
    unit: str = ""
    description: str = ""


@dataclass(frozen=True)
class Verdict:
    """All criteria of a trial; ``passed`` is true when every criterion passed."""

    criteria: tuple[CriterionResult, ...]
    failure: str | None = None
    """Set when the trial could not be screened (e.g. the simulation diverged)."""

    @property
    def passed(self) -> bool:
        return self.failure is None and all(c.passed for c in self.criteria)

    @property
    def failed_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.criteria if not c.passed)
