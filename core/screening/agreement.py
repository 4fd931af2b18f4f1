"""Agreement of two reviewers (four-eyes review): Cohen's kappa per channel and per failing
criterion, each reviewer against the screening, and where they disagree most.

A pure function over the reviewed trials (:class:`ReviewedTrial`); the store gathers them
(``store.decisions.reviewed_trials``), ``lim-core agreement``, the TUI and the report show
the result.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

PASSED_CELL = "(passed)"
"""The criterion cell of trials that passed every criterion."""

STATUSES = ("pending", "awaiting", "agreed", "disputed", "resolved")
"""A four-eyes trial's review status: no decision, one reviewer's, two that agree, two that
differ, settled by a third reviewer or a joint decision."""


@dataclass(frozen=True)
class ReviewedTrial:
    """One trial of a four-eyes campaign as its two reviewers left it.

    ``first`` and ``second`` are ``(reviewer, verdict)`` of each reviewer's standing
    decision (``None``: not decided); ``passed`` and ``failed`` the current screening;
    ``status`` one of :data:`STATUSES`, ``verdict`` the one agreed or resolved on.
    """

    trial_id: int
    channel: str
    passed: bool
    failed: tuple[str, ...]
    first: tuple[str, str] | None
    second: tuple[str, str] | None
    status: str
    verdict: str | None = None


def cohen_kappa(pairs: Iterable[tuple[str, str]]) -> dict:
    """Cohen's kappa of two raters' approve/reject verdicts.

    Returns ``pairs`` (how many), the 2x2 ``table`` (rows: the first rater's approve,
    reject; columns: the second's), ``observed`` agreement p_o, ``expected`` agreement by
    chance p_e (from each rater's own proportions) and ``kappa`` = (p_o - p_e) / (1 - p_e);
    ``kappa`` is ``None`` when undefined (no pairs, or both raters gave one and the same
    verdict throughout).

    Examples
    --------
    >>> k = cohen_kappa([("approve", "approve")] * 6 + [("reject", "reject")] * 2
    ...                 + [("approve", "reject"), ("reject", "approve")])
    >>> k["table"], k["observed"], round(k["expected"], 2), round(k["kappa"], 4)
    ([[6, 1], [1, 2]], 0.8, 0.58, 0.5238)
    """
    table = [[0, 0], [0, 0]]
    for a, b in pairs:
        table[_index(a)][_index(b)] += 1
    n = sum(map(sum, table))
    if n == 0:
        return {"pairs": 0, "table": table, "observed": None, "expected": None, "kappa": None}
    observed, expected = chance_agreement(table)
    return {"pairs": n, "table": table, "observed": observed, "expected": expected,
            "kappa": kappa_of(table)}


def chance_agreement(table: Sequence[Sequence[float]]) -> tuple[float, float]:
    """(p_o, p_e) of a non-empty 2 x 2 table: the share on its diagonal, and the agreement
    by chance from its row and column sums."""
    n = sum(map(sum, table))
    observed = (table[0][0] + table[1][1]) / n
    rows = [table[0][0] + table[0][1], table[1][0] + table[1][1]]
    cols = [table[0][0] + table[1][0], table[0][1] + table[1][1]]
    return observed, (rows[0] * cols[0] + rows[1] * cols[1]) / n**2


def kappa_of(table: Sequence[Sequence[float]]) -> float | None:
    """Cohen's kappa (p_o - p_e) / (1 - p_e) of a 2 x 2 table of counts; ``None`` when
    undefined (no pairs, or chance agreement 1). The report's kappa of a reviewer against
    the screening is this too (:func:`lim.core.report.stats.cohen_kappa`)."""
    if sum(map(sum, table)) == 0:
        return None
    observed, expected = chance_agreement(table)
    if expected >= 1.0 - 1e-12:
        return None
    return float((observed - expected) / (1.0 - expected))


def _index(verdict: str) -> int:
    if verdict not in ("approve", "reject"):
        raise ValueError(f"expected approve or reject, got {verdict!r}")
    return 0 if verdict == "approve" else 1


def agreement(trials: Sequence[ReviewedTrial], top: int = 10) -> dict:
    """The agreement of a four-eyes review.

    Parameters
    ----------
    trials : sequence of ReviewedTrial
    top : int
        How many cells (channel, criterion) the ``disagree_most`` list keeps.

    Returns
    -------
    dict
        ``trials`` (count), ``status`` (count per status), ``pairs`` (trials both
        reviewers decided), ``overall`` (:func:`cohen_kappa` of every pair),
        ``by_channel`` and ``by_criterion`` ({name: kappa document}; a trial counts under
        each criterion it failed, :data:`PASSED_CELL` when it failed none),
        ``against_screening`` ({reviewer: {"approve_passed", "approve_failed",
        "reject_passed", "reject_failed"}}: each reviewer's verdicts against the
        screening), ``disagree_most`` (cells ``channel``, ``criterion``, ``pairs``,
        ``disagreements``, ``rate``, most disagreements first) and ``queue`` (the disputed
        trial ids, ascending).

    Examples
    --------
    >>> t = [ReviewedTrial(1, "u1", True, (), ("ann", "approve"), ("bob", "approve"), "agreed",
    ...                    "approve"),
    ...      ReviewedTrial(2, "u1", False, ("max_abs_dx",), ("ann", "approve"),
    ...                    ("bob", "reject"), "disputed")]
    >>> a = agreement(t)
    >>> a["pairs"], a["queue"], a["overall"]["observed"], a["disagree_most"][0]["criterion"]
    (2, [2], 0.5, 'max_abs_dx')
    """
    status = {s: 0 for s in STATUSES}
    for t in trials:
        status[t.status] = status.get(t.status, 0) + 1
    paired = [t for t in trials if t.first is not None and t.second is not None]
    by_channel: dict[str, list[tuple[str, str]]] = {}
    by_criterion: dict[str, list[tuple[str, str]]] = {}
    cells: dict[tuple[str, str], list[int]] = {}
    for t in paired:
        assert t.first is not None and t.second is not None  # paired
        pair = (t.first[1], t.second[1])
        by_channel.setdefault(t.channel, []).append(pair)
        for name in t.failed or (PASSED_CELL,):
            by_criterion.setdefault(name, []).append(pair)
            cell = cells.setdefault((t.channel, name), [0, 0])
            cell[0] += 1
            cell[1] += pair[0] != pair[1]
    return {
        "trials": len(trials), "status": status, "pairs": len(paired),
        "overall": cohen_kappa(pair for pairs in by_channel.values() for pair in pairs),
        "by_channel": {k: cohen_kappa(v) for k, v in sorted(by_channel.items())},
        "by_criterion": {k: cohen_kappa(v) for k, v in sorted(by_criterion.items())},
        "against_screening": _against_screening(trials),
        "disagree_most": _disagree_most(cells, top),
        "queue": sorted(t.trial_id for t in trials if t.status == "disputed"),
    }


def _against_screening(trials: Sequence[ReviewedTrial]) -> dict[str, dict[str, int]]:
    """Per reviewer, the 2x2 confusion of their standing verdicts against the screening."""
    out: dict[str, dict[str, int]] = {}
    for t in trials:
        for decided in (t.first, t.second):
            if decided is None:
                continue
            reviewer, verdict = decided
            cell = out.setdefault(reviewer, {"approve_passed": 0, "approve_failed": 0,
                                             "reject_passed": 0, "reject_failed": 0})
            cell[f"{verdict}_{'passed' if t.passed else 'failed'}"] += 1
    return dict(sorted(out.items()))


def _disagree_most(cells: dict[tuple[str, str], list[int]], top: int) -> list[dict]:
    order = sorted(((-d, -d / n, ch, name) for (ch, name), (n, d) in cells.items() if d))
    return [{"channel": ch, "criterion": name, "pairs": cells[ch, name][0],
             "disagreements": -d, "rate": -rate} for d, rate, ch, name in order[:top]]
