"""The outcome of screening a trial: one result per criterion and an overall verdict."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CriterionResult:
    """One criterion on one trial.

    Attributes
    ----------
    name : str
        Stable identifier, e.g. ``"max_abs_<output>"`` or ``"<output>_zero_crossings"``.
    value : float
        What was measured, in the unit given in ``unit`` (the output's, or a dimensionless
        shape score).
    limit : str
        The limit as a human-readable interval, e.g. ``"0.5..7"`` or ``"<= 0.1"``.
    passed : bool
    unit : str
    description : str
    low, high : float
        The limit as numbers: passes when ``low <= value <= high`` (``0`` and ``inf``: no
        bound).
    quiet : float or None
        Passes anyway when the output's peak stays within this.
    output : str
        The output the criterion measures ("" when unknown).
    """

    name: str
    value: float
    limit: str
    passed: bool
    unit: str = ""
    description: str = ""
    low: float = 0.0
    high: float = float("inf")
    quiet: float | None = None
    output: str = ""

    @property
    def failed_bound(self) -> str | None:
        """``"below"`` or ``"above"`` the limit when failed (``None`` when passed)."""
        if self.passed or self.value != self.value:  # NaN: not measured
            return None
        return "below" if self.value < self.low else "above"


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
