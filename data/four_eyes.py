"""Four-eyes review in the store: a campaign's ``reviewers_required`` (1 or 2), the role a
decision takes, and the review status derived from a trial's history (cached in
``trials.review`` and ``trials.review_verdict`` in the same transaction as the decision).

With two reviewers required, each trial has two slots, ``first`` and ``second``, held by
two distinct reviewers (each reviewer's latest standing decision in their slot). The trial
is *agreed* when both verdicts are the same, *disputed* when they differ, *resolved* once a
third reviewer's decision (``resolution``) or a ``joint`` one stands, *awaiting* with one
decision and *pending* with none. The batch's automatic approval (role ``auto``, or reviewer
``auto`` in a decision made before the campaign required two) counts as no reviewer.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Sequence
from dataclasses import dataclass

from lim.core.base.errors import BadInput, Hint
from lim.data.records import DecisionEvent
from lim.data.sql import CHUNK

ROLES = ("first", "second", "resolution", "joint")
"""The roles a reviewer may ask for (``None``: the store picks ``first`` or ``second``)."""
AUTO = "auto"
"""The role of the batch's approval of passing trials: no reviewer."""
RESOLVING = ("resolution", "joint")


@dataclass(frozen=True)
class ReviewState:
    """A four-eyes trial's review: its status, the verdict agreed or resolved on, and the
    standing decision in each slot (``None``: empty)."""

    status: str
    verdict: str | None
    first: DecisionEvent | None
    second: DecisionEvent | None
    resolution: DecisionEvent | None

    def holds(self, reviewer: str) -> str | None:
        """The slot ``reviewer``'s standing decision is in (``first``/``second``), or None."""
        for slot in ("first", "second"):
            event = getattr(self, slot)
            if event is not None and event.reviewer == reviewer:
                return slot
        return None


def review_state(history: Sequence[DecisionEvent]) -> ReviewState:
    """The review status of a trial from its whole history (oldest first)."""
    cancelled = {e.cancels for e in history if e.event == "undo"}
    standing = [e for e in history if e.event == "decide" and e.id not in cancelled
                and not _automatic(e)]

    def latest(roles) -> DecisionEvent | None:
        found = [e for e in standing if e.role in roles]
        return found[-1] if found else None

    first, second = latest((None, "first")), latest(("second",))
    resolution = latest(RESOLVING)
    if resolution is not None:
        return ReviewState("resolved", resolution.verdict, first, second, resolution)
    if first is not None and second is not None:
        agreed = first.verdict == second.verdict
        return ReviewState("agreed" if agreed else "disputed",
                           first.verdict if agreed else None, first, second, None)
    status = "pending" if first is None and second is None else "awaiting"
    return ReviewState(status, None, first, second, None)


def _automatic(event: DecisionEvent) -> bool:
    """The batch's approval of a passing trial: no reviewer's decision (reviewer ``auto``
    with no role: recorded before the campaign required two reviewers)."""
    return event.role == AUTO or (event.role is None and event.reviewer == AUTO)


def role_for(trial_id: int, state: ReviewState | None, reviewer: str,
             asked: str | None) -> str | None:
    """The role a decision by ``reviewer`` takes (``state`` None: one reviewer required):
    ``first`` or ``second`` by default (whichever slot is free, or the reviewer's own), a
    ``resolution`` when a third reviewer decides a disputed trial.

    Raises
    ------
    BadInput
        A role asked for where one reviewer is required; a second decision by the first
        reviewer; a third reviewer's decision on a trial its two reviewers agree on; a
        resolution of a trial that is not disputed, or by one of its two reviewers.
    """
    if asked is not None and asked not in (*ROLES, AUTO):
        raise BadInput(f"expected one of {', '.join(ROLES)}, got {asked!r}", param="role",
                       value=asked)
    if state is None:
        if asked not in (None, AUTO):
            raise BadInput(f"trial {trial_id}: its campaign requires one reviewer; a {asked} "
                           "decision needs a four-eyes campaign (reviewers_required 2)",
                           param="role", value=asked)
        return None
    if asked == AUTO:
        return AUTO
    mine = state.holds(reviewer)
    if asked in RESOLVING:
        return _resolving(trial_id, state, reviewer, asked, mine)
    if (asked is None and mine is None and state.status in ("disputed", "resolved")
            and state.second is not None):
        return "resolution"  # a third reviewer on a disputed trial settles it
    if asked == "second" or (asked is None and mine is None and state.first is not None):
        return _second(trial_id, state, reviewer, mine)
    if asked == "first" and mine != "first" and (mine or state.first) is not None:
        raise BadInput(f"trial {trial_id}: its first decision is another reviewer's, or "
                       "yours is its second", param="role", value=asked)
    return mine or "first"


def _second(trial_id: int, state: ReviewState, reviewer: str, mine: str | None) -> str:
    if mine == "first":
        raise BadInput(f"trial {trial_id}: you made its first decision; the second must be "
                       "another reviewer's", param="role", value="second")
    if state.second is not None and mine != "second":
        raise BadInput(f"trial {trial_id}: already decided by two reviewers "
                       f"({_who(state)}), who agree; only a disputed trial is resolved",
                       param="role", value="second")
    return "second"


def _resolving(trial_id: int, state: ReviewState, reviewer: str, asked: str,
               mine: str | None) -> str:
    if state.status not in ("disputed", "resolved"):
        raise BadInput(f"trial {trial_id}: is {state.status}, not disputed; only a disputed "
                       "trial is resolved", param="role", value=asked)
    if asked == "resolution" and mine is not None:
        raise BadInput(f"trial {trial_id}: you are one of its two reviewers ({_who(state)}); "
                       "a resolution is a third reviewer's (or make it a joint decision)",
                       param="role", value=asked, hint=Hint("role", "together", "joint"))
    return asked


def _who(state: ReviewState) -> str:
    return " and ".join(e.reviewer for e in (state.first, state.second) if e is not None)


def required_of(c: sqlite3.Connection, trial_ids: Sequence[int]) -> dict[int, int]:
    """The reviewers each trial's campaign requires (1 for a trial of no campaign)."""
    out: dict[int, int] = {}
    ids = [int(t) for t in trial_ids]
    for start in range(0, len(ids), CHUNK):
        chunk = ids[start:start + CHUNK]
        marks = ", ".join("?" * len(chunk))
        out.update(c.execute(f"SELECT t.id, coalesce(c.reviewers_required, 1) FROM trials t "
                             f"LEFT JOIN campaigns c ON c.id = t.campaign_id WHERE t.id IN "
                             f"({marks})", chunk).fetchall())
    return out


def refresh(c: sqlite3.Connection, histories: dict[int, list[DecisionEvent]],
            required: dict[int, int]) -> None:
    """Rewrite the review cache of the trials of ``histories`` (inside the write)."""
    rows: list[tuple[str | None, str | None, int]] = []
    for tid, history in histories.items():
        if required.get(tid, 1) < 2:
            rows.append((None, None, tid))
        else:
            state = review_state(history)
            rows.append((state.status, state.verdict, tid))
    c.executemany("UPDATE trials SET review = ?, review_verdict = ? WHERE id = ?", rows)


def visible_history(history: Sequence[DecisionEvent], reviewer: str
                    ) -> tuple[list[DecisionEvent], int]:
    """The history of a four-eyes trial as ``reviewer`` may see it, and how many events are
    hidden: while the trial awaits its second decision and ``reviewer`` holds neither slot,
    every event of another reviewer (their decision, undo, comment) is left out, so the
    second decision is made blind; once ``reviewer`` has decided, or the trial has two
    decisions (a third reviewer resolving it sees both), everything is shown."""
    state = review_state(history)
    if state.status != "awaiting" or state.holds(reviewer) is not None:
        return list(history), 0
    mine = [e for e in history if e.reviewer == reviewer]
    return mine, len(history) - len(mine)


def undo_target(history: Sequence[DecisionEvent], reviewer: str, event_id: int | None
                ) -> DecisionEvent | None:
    """The decision an undo takes back in a four-eyes trial: the decide event ``event_id``
    while it stands, else ``reviewer``'s own latest standing decision (the trial's latest
    may be the other reviewer's); ``None``: none."""
    cancelled = {e.cancels for e in history if e.event == "undo"}
    standing = [e for e in history if e.event == "decide" and e.id not in cancelled
                and not _automatic(e)]
    if event_id is not None:
        return next((e for e in standing if e.id == event_id), None)
    mine = [e for e in standing if e.reviewer == reviewer]
    return mine[-1] if mine else None
