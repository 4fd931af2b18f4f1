"""The analysts' decisions (``store.decisions``): the append-only ``decisions`` history of
each trial, its comments, decision groups (many trials at once, undone together) and the
standing decision derived from the history (cached in ``trials.decision``)."""

from __future__ import annotations

import sqlite3
from collections.abc import Iterable, Sequence

from lim.core.base.errors import BadInput, Hint
from lim.core.screening.agreement import ReviewedTrial
from lim.data import four_eyes
from lim.data.errors import UnknownId
from lim.data.records import DecisionEvent, DecisionGroup, GroupPreview, GroupUndo, utc_now
from lim.data.sql import CHUNK, Connected, inserted_id, ranges_text, require_trial
from lim.data.trial_filter import TrialFilter

VERDICTS = ("approve", "reject")

_EVENT_COLUMNS = ("id, trial_id, event, verdict, cancels, reviewer, at, comment, group_id, "
                  "role")
_GROUP_COLUMNS = ("g.id, g.at, g.reviewer, g.verdict, g.comment, g.description, g.count, "
                  "g.against_screening, g.undoes, (SELECT min(u.id) FROM decision_groups u "
                  "WHERE u.undoes = g.id) AS undone_by")


def standing_decision(history: Sequence[DecisionEvent]) -> DecisionEvent | None:
    """The current decision: decide events not cancelled by an undo, the latest wins."""
    stack: list[DecisionEvent] = []
    for e in history:
        if e.event == "decide":
            stack.append(e)
        elif e.event == "undo":
            stack = [s for s in stack if s.id != e.cancels]
    return stack[-1] if stack else None


class Decisions:
    """Decide, undo and comment on trials, one at a time or in groups (``store.decisions``).

    Every write appends events and rewrites the ``trials.decision`` cache from the history in
    the same transaction.
    """

    def __init__(self, store: Connected):
        self._store = store

    # ----------------------------------------------------------------- one trial

    def decide(self, trial_id: int, verdict: str, reviewer: str,
               comment: str | None = None, role: str | None = None) -> DecisionEvent:
        """Record ``approve`` or ``reject``; durable when this returns.

        In a four-eyes campaign (:meth:`require_reviewers`) the decision takes a ``role``
        (:func:`lim.data.four_eyes.role_for`): by default ``first``, or ``second`` when
        another reviewer made the first; ``second`` asks to be the independent second
        reviewer (refused to the first one), ``resolution`` (a third reviewer) and
        ``joint`` settle a disputed trial. A role is refused where one reviewer is required.
        """
        if verdict not in VERDICTS:
            raise BadInput(f"expected approve or reject, got {verdict!r}", param="verdict",
                           value=verdict)
        return self._append(trial_id, "decide", verdict, reviewer, comment, role=role)

    def undo(self, trial_id: int, reviewer: str, comment: str | None = None,
             event_id: int | None = None, own: bool = False) -> DecisionEvent:
        """Cancel the standing decision (a new event; nothing is deleted).

        With ``event_id`` (the decide event a reviewer wants to take back), refuse with
        :class:`BadInput` unless that event is still the standing one, so an undo never
        cancels a later decision made by someone else. With ``own``, refuse unless the
        standing decision is ``reviewer``'s. The returned event's ``cancels`` is the id of
        the decision taken back (:meth:`event` reads it).
        """
        return self._append(trial_id, "undo", None, reviewer, comment, expect=event_id,
                            own=own)

    def comment(self, trial_id: int, reviewer: str, text: str) -> DecisionEvent:
        """A comment-only event: the current decision is unchanged."""
        if not text or not text.strip():
            raise BadInput("must not be empty", param="text", value=text)
        return self._append(trial_id, "comment", None, reviewer, text)

    def event(self, event_id: int) -> DecisionEvent:
        """One event of the decision history by id."""
        with self._store._read() as c:
            row = c.execute(f"SELECT {_EVENT_COLUMNS} FROM decisions WHERE id = ?",
                            (event_id,)).fetchone()
        if row is None:
            raise UnknownId(f"no such decision event {event_id!r} in {self._store.path}",
                            param="event_id", value=event_id)
        return DecisionEvent(*row)

    def history(self, trial_id: int) -> list[DecisionEvent]:
        """Every event of the trial, oldest first."""
        with self._store._read() as c:
            require_trial(c, trial_id, self._store.path)
            return _history(c, trial_id)

    def current(self, trial_id: int) -> DecisionEvent | None:
        """The standing decide event, derived from the history (``None``: pending)."""
        return standing_decision(self.history(trial_id))

    def standing_comments(self, trial_ids: Iterable[int]) -> dict[int, str | None]:
        """Per trial, the comment that stands: the latest of its standing decision's comment
        and its comment-only events (``None``: no comment)."""
        with self._store._read() as c:
            histories = _histories(c, [int(t) for t in trial_ids])
        out: dict[int, str | None] = {}
        for tid, history in histories.items():
            standing = standing_decision(history)
            text = None
            for e in history:
                if e.comment and (e.event == "comment" or (standing and e.id == standing.id)):
                    text = e.comment
            out[tid] = text
        return out

    def approve_pending(self, trial_ids: Iterable[int], reviewer: str,
                        comment: str | None = None) -> list[int]:
        """Approve, in ONE transaction, those of ``trial_ids`` that have no standing decision.

        Returns the ids approved. A trial an analyst decides meanwhile is left alone: the
        check and the approvals happen under the same write lock.
        """
        _check_reviewer(reviewer)
        _check_length(comment, MAX_COMMENT_CHARS, "comment")
        ids = [int(i) for i in trial_ids]
        done: list[int] = []
        with self._store._write() as c:
            at = utc_now()
            for start in range(0, len(ids), CHUNK):
                chunk = ids[start:start + CHUNK]
                marks = ", ".join("?" * len(chunk))
                pending = [r[0] for r in c.execute(
                    f"SELECT id FROM trials WHERE id IN ({marks}) AND decision IS NULL "
                    "ORDER BY id", chunk)]
                required = four_eyes.required_of(c, pending)
                c.executemany("INSERT INTO decisions (trial_id, event, verdict, cancels, "
                              "reviewer, at, comment, role) VALUES (?, 'decide', 'approve', "
                              "NULL, ?, ?, ?, ?)",
                              [(t, reviewer, at, comment,
                                four_eyes.AUTO if required[t] > 1 else None) for t in pending])
                c.executemany("UPDATE trials SET decision = 'approve', reviewer = ?, "
                              "decided_at = ? WHERE id = ?", [(reviewer, at, t) for t in pending])
                _refresh_reviews(c, pending, required)
                done.extend(pending)
        return done

    def _append(self, trial_id, event, verdict, reviewer, comment, expect=None, own=False,
                role=None) -> DecisionEvent:
        _check_reviewer(reviewer)
        _check_length(comment, MAX_COMMENT_CHARS, "text" if event == "comment" else "comment")
        with self._store._write() as c:
            require_trial(c, trial_id, self._store.path)
            history = _history(c, trial_id)
            required = four_eyes.required_of(c, [trial_id])
            state = four_eyes.review_state(history) if required[trial_id] > 1 else None
            standing = standing_decision(history)
            cancels = None
            if event == "undo":
                if state is not None:  # four eyes: the named event, else one's own slot
                    standing = four_eyes.undo_target(history, reviewer, expect) or standing
                cancels = _undoable(trial_id, standing, reviewer, expect, own).id
            elif event == "decide":
                role = four_eyes.role_for(trial_id, state, reviewer, role)
            at = utc_now()
            cur = c.execute("INSERT INTO decisions (trial_id, event, verdict, cancels, "
                            "reviewer, at, comment, role) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                            (trial_id, event, verdict, cancels, reviewer, at, comment, role))
            eid = inserted_id(cur)
            new = DecisionEvent(eid, trial_id, event, verdict, cancels, reviewer, at, comment,
                                role=role)
            if event != "comment":
                _refresh_reviews(c, [trial_id], required, {trial_id: [*history, new]})
                current = standing_decision([*history, new])
                c.execute("UPDATE trials SET decision = ?, reviewer = ?, decided_at = ? "
                          "WHERE id = ?", (current and current.verdict,
                                           current and current.reviewer,
                                           current and current.at, trial_id))
        return new

    # ----------------------------------------------------------------- four eyes

    def require_reviewers(self, count: int, campaign_id: int | None = None) -> list[int]:
        """Require ``count`` (1 or 2) independent reviewers per trial of a campaign (every
        campaign when ``campaign_id`` is None); returns the campaign ids changed.

        The review cache of their trials is rewritten in the same transaction; decisions
        made before count as first decisions (their reviewers'), none is changed.

        Raises
        ------
        BadInput
            ``count`` not 1 or 2, or no campaign stored.
        UnknownId
            No such campaign.
        """
        if count not in (1, 2) or isinstance(count, bool):
            raise BadInput(f"expected 1 or 2 reviewers per trial, got {count!r}",
                           param="reviewers_required", value=count)
        with self._store._write() as c:
            ids = [r[0] for r in c.execute("SELECT id FROM campaigns ORDER BY id")]
            if campaign_id is not None:
                if int(campaign_id) not in ids:
                    raise UnknownId(f"no such campaign {campaign_id!r} in {self._store.path}",
                                    param="campaign_id", value=campaign_id)
                ids = [int(campaign_id)]
            if not ids:
                raise BadInput(f"no campaign in {self._store.path}: its trials were stored "
                               "without one", param="campaign_id")
            marks = ", ".join("?" * len(ids))
            c.execute(f"UPDATE campaigns SET reviewers_required = ? WHERE id IN ({marks})",
                      [count, *ids])
            trials = [r[0] for r in c.execute(
                f"SELECT id FROM trials WHERE campaign_id IN ({marks}) ORDER BY id", ids)]
            required = {t: count for t in trials}
            if count == 1:
                four_eyes.refresh(c, {t: [] for t in trials}, required)
            else:
                _refresh_reviews(c, trials, required)
        return ids

    def review(self, trial_id: int) -> four_eyes.ReviewState | None:
        """The trial's four-eyes review (``None``: its campaign requires one reviewer)."""
        with self._store._read() as c:
            require_trial(c, trial_id, self._store.path)
            if four_eyes.required_of(c, [trial_id])[trial_id] < 2:
                return None
            return four_eyes.review_state(_history(c, trial_id))

    def history_for(self, trial_id: int, reviewer: str) -> tuple[list[DecisionEvent], int]:
        """The trial's history as ``reviewer`` may see it and the count of events hidden
        (:func:`lim.data.four_eyes.visible_history`: a second reviewer does not see the
        first one's decision until deciding; the whole history in a campaign of one
        reviewer)."""
        with self._store._read() as c:
            require_trial(c, trial_id, self._store.path)
            history = _history(c, trial_id)
            if four_eyes.required_of(c, [trial_id])[trial_id] < 2:
                return history, 0
        return four_eyes.visible_history(history, reviewer)

    def reviewed_trials(self, campaign_id: int | None = None) -> list[ReviewedTrial]:
        """Every trial of a four-eyes campaign (of ``campaign_id`` when given) as its two
        reviewers left it, by id, for :func:`lim.core.screening.agreement.agreement`."""
        sql = ("SELECT t.id, t.channel, t.passed, t.failed_criteria FROM trials t JOIN "
               "campaigns c ON c.id = t.campaign_id WHERE c.reviewers_required > 1")
        params: list = []
        if campaign_id is not None:
            sql, params = sql + " AND c.id = ?", [int(campaign_id)]
        with self._store._read() as c:
            rows = c.execute(sql + " ORDER BY t.id", params).fetchall()
            histories = _histories(c, [r[0] for r in rows])
        out = []
        for tid, channel, passed, failed in rows:
            state = four_eyes.review_state(histories[tid])
            out.append(ReviewedTrial(
                tid, channel, passed == 1, tuple(failed.split(",")) if failed else (),
                _slot(state.first), _slot(state.second), state.status, state.verdict))
        return out

    # ----------------------------------------------------------------- groups

    def group_preview(self, selection: Iterable[int] | TrialFilter, verdict: str
                      ) -> GroupPreview:
        """What :meth:`decide_group` would record, without storing anything.

        Raises
        ------
        BadInput
            ``verdict`` is not approve/reject, or the selection is empty.
        UnknownId
            An id of ``selection`` is not stored.
        """
        _check_verdict(verdict)
        with self._store._read() as c:
            ids = self._selection(c, selection)
            return GroupPreview(len(ids), _against(c, ids, verdict), ids)

    def decide_group(self, selection: Iterable[int] | TrialFilter, verdict: str,
                     reviewer: str, comment: str | None = None,
                     description: str | None = None, role: str | None = None
                     ) -> DecisionGroup:
        """Record ``verdict`` on every selected trial in ONE transaction, as one group.

        Each trial gets its own decide event (its history reads as if decided one by one);
        the events share the new group's id, so :meth:`undo_group` takes them back
        together. A :class:`~lim.data.trial_filter.TrialFilter` is resolved inside the
        transaction: the count recorded is the count decided.

        Parameters
        ----------
        selection : iterable of int, or TrialFilter
        verdict : {"approve", "reject"}
        reviewer : str
        comment : str, optional
            Stored on every event of the group.
        description : str, optional
            What the selection was; default the filter's CLI form or the id ranges.
        role : str, optional
            As :meth:`decide`, for every trial of a four-eyes campaign (each takes its own
            role; one refusal refuses the group).

        Returns
        -------
        DecisionGroup
            With ``count`` and ``against_screening`` (approvals of failed trials and
            rejections of passed ones, as they stood).

        Raises
        ------
        BadInput
            Bad verdict or reviewer, or an empty selection (nothing stored).
        UnknownId
            An id that is not stored (nothing stored).
        """
        _check_verdict(verdict)
        _check_reviewer(reviewer)
        _check_length(comment, MAX_COMMENT_CHARS, "comment")
        if description is None:
            description = (selection.describe() if isinstance(selection, TrialFilter)
                           else None)
        with self._store._write() as c:
            ids = self._selection(c, selection)
            if description is None:
                description = "ids " + ranges_text(ids)
            against = _against(c, ids, verdict)
            roles = _group_roles(c, ids, reviewer, role)
            at = utc_now()
            cur = c.execute("INSERT INTO decision_groups (at, reviewer, verdict, comment, "
                            "description, count, against_screening, undoes) VALUES "
                            "(?, ?, ?, ?, ?, ?, ?, NULL)",
                            (at, reviewer, verdict, comment, description, len(ids), against))
            gid = inserted_id(cur)
            c.executemany("INSERT INTO decisions (trial_id, event, verdict, cancels, reviewer, "
                          "at, comment, group_id, role) VALUES (?, 'decide', ?, NULL, ?, ?, ?, "
                          "?, ?)", [(t, verdict, reviewer, at, comment, gid, roles.get(t))
                                    for t in ids])
            c.executemany("UPDATE trials SET decision = ?, reviewer = ?, decided_at = ? "
                          "WHERE id = ?", [(verdict, reviewer, at, t) for t in ids])
            if roles:
                _refresh_reviews(c, list(roles), {t: 2 for t in roles})
            return DecisionGroup(gid, at, reviewer, verdict, comment, description, len(ids),
                                 against)

    def undo_group(self, group_id: int, reviewer: str, comment: str | None = None
                   ) -> GroupUndo:
        """Take back, in ONE transaction, the events of a group still standing.

        Each event of group ``group_id`` that is still its trial's standing decision gets
        an undo event (as :meth:`undo` with ``event_id`` would); an event a later decision
        superseded is left alone and counted in ``skipped``. The undo events form a new
        group (verdict ``"undo"``, ``undoes`` = ``group_id``).

        Raises
        ------
        UnknownId
            No such group.
        BadInput
            The group is another reviewer's, is itself an undo, was already undone, or has
            no event left to take back (nothing stored).
        """
        _check_reviewer(reviewer)
        _check_length(comment, MAX_COMMENT_CHARS, "comment")
        with self._store._write() as c:
            g = self._group(c, group_id)
            _check_group_undoable(g, reviewer)
            events = c.execute("SELECT id, trial_id FROM decisions WHERE group_id = ? AND "
                               "event = 'decide' ORDER BY id", (g.id,)).fetchall()
            histories = _histories(c, [t for _, t in events])
            undo: list[tuple[int, int]] = []
            skipped: list[tuple[int, int]] = []
            for eid, tid in events:
                standing = standing_decision(histories[tid])
                (undo if standing is not None and standing.id == eid else skipped).append(
                    (eid, tid))
            if not undo:
                raise BadInput(f"group {g.id}: nothing to take back, all {len(events)} of its "
                               "decisions were superseded by later ones", value=g.id)
            at = utc_now()
            description = f"undo of group {g.id}"
            cur = c.execute("INSERT INTO decision_groups (at, reviewer, verdict, comment, "
                            "description, count, against_screening, undoes) VALUES "
                            "(?, ?, 'undo', ?, ?, ?, 0, ?)",
                            (at, reviewer, comment, description, len(undo), g.id))
            gid = inserted_id(cur)
            updates = []
            for eid, tid in undo:
                cursor = c.execute("INSERT INTO decisions (trial_id, event, verdict, cancels, "
                                   "reviewer, at, comment, group_id) VALUES "
                                   "(?, 'undo', NULL, ?, ?, ?, ?, ?)",
                                   (tid, eid, reviewer, at, comment, gid))
                new_id = inserted_id(cursor)
                new = DecisionEvent(new_id, tid, "undo", None, eid, reviewer, at, comment, gid)
                current = standing_decision([*histories[tid], new])
                updates.append((current and current.verdict, current and current.reviewer,
                                current and current.at, tid))
            c.executemany("UPDATE trials SET decision = ?, reviewer = ?, decided_at = ? "
                          "WHERE id = ?", updates)
            _refresh_reviews(c, [t for _, t in undo])
            group = DecisionGroup(gid, at, reviewer, "undo", comment, description, len(undo),
                                  0, g.id)
        return GroupUndo(group, len(undo), len(skipped), sorted(t for _, t in skipped))

    def groups(self, reviewer: str | None = None) -> list[DecisionGroup]:
        """Every decision group (of ``reviewer`` when given), oldest first."""
        sql, params = f"SELECT {_GROUP_COLUMNS} FROM decision_groups g", []
        if reviewer is not None:
            sql, params = sql + " WHERE g.reviewer = ?", [reviewer]
        with self._store._read() as c:
            return [DecisionGroup(*r) for r in c.execute(sql + " ORDER BY g.id", params)]

    def group(self, group_id: int) -> DecisionGroup:
        """One group by id (:class:`UnknownId` when there is none)."""
        with self._store._read() as c:
            return self._group(c, group_id)

    def last_group(self, reviewer: str) -> DecisionGroup | None:
        """``reviewer``'s newest approve/reject group not undone yet (what the TUI's U takes
        back), or ``None``."""
        with self._store._read() as c:
            row = c.execute(f"SELECT {_GROUP_COLUMNS} FROM decision_groups g WHERE "
                            "g.reviewer = ? AND g.verdict != 'undo' AND NOT EXISTS (SELECT 1 "
                            "FROM decision_groups u WHERE u.undoes = g.id) ORDER BY g.id DESC "
                            "LIMIT 1", (reviewer,)).fetchone()
        return None if row is None else DecisionGroup(*row)

    def _group(self, c: sqlite3.Connection, group_id) -> DecisionGroup:
        row = c.execute(f"SELECT {_GROUP_COLUMNS} FROM decision_groups g WHERE g.id = ?",
                        (group_id,)).fetchone()
        if row is None:
            raise UnknownId(f"no such decision group {group_id!r} in {self._store.path}",
                            param="group_id", value=group_id)
        return DecisionGroup(*row)

    def _selection(self, c: sqlite3.Connection, selection) -> list[int]:
        """The stored trial ids of ``selection`` (ids or a filter), ascending, non-empty."""
        if isinstance(selection, TrialFilter):
            where, params = selection.to_sql()
            ids = [r[0] for r in c.execute(f"SELECT id FROM trials{where} ORDER BY id",
                                           params)]
            if not ids:
                raise BadInput(f"no trial matches {selection.describe()!r}", param="selection",
                               value=selection)
            return ids
        if isinstance(selection, str | bytes):
            raise BadInput("expected trial ids or a TrialFilter", param="selection",
                           value=selection)
        try:
            ids = sorted({int(i) for i in selection})
        except (TypeError, ValueError):
            raise BadInput("expected trial ids or a TrialFilter", param="selection",
                           value=selection) from None
        if not ids:
            raise BadInput("no trials given", param="selection")
        found: set[int] = set()
        for start in range(0, len(ids), CHUNK):
            chunk = ids[start:start + CHUNK]
            found.update(r[0] for r in c.execute(
                f"SELECT id FROM trials WHERE id IN ({', '.join('?' * len(chunk))})", chunk))
        missing = [i for i in ids if i not in found]
        if missing:
            what = "trial" if len(missing) == 1 else "trials"
            raise UnknownId(f"no such {what} {ranges_text(missing)} in {self._store.path} "
                            "(nothing decided)", param="selection", value=missing)
        return ids


def _slot(event: DecisionEvent | None) -> tuple[str, str] | None:
    return None if event is None or event.verdict is None else (event.reviewer, event.verdict)


def _group_roles(c: sqlite3.Connection, ids: list[int], reviewer: str, asked: str | None
                 ) -> dict[int, str | None]:
    """The role of each trial of a group that belongs to a four-eyes campaign (the others:
    none, and ``asked`` refused on them as on one trial)."""
    required = four_eyes.required_of(c, ids)
    four = [t for t in ids if required[t] > 1]
    if asked is not None and len(four) < len(ids):
        four_eyes.role_for(next(t for t in ids if required[t] < 2), None, reviewer, asked)
    histories = _histories(c, four)
    return {t: four_eyes.role_for(t, four_eyes.review_state(histories[t]), reviewer, asked)
            for t in four}


def _refresh_reviews(c: sqlite3.Connection, trial_ids: list[int],
                     required: dict[int, int] | None = None,
                     histories: dict[int, list[DecisionEvent]] | None = None) -> None:
    """Rewrite the review cache of those of ``trial_ids`` in a four-eyes campaign."""
    required = required if required is not None else four_eyes.required_of(c, trial_ids)
    four = [t for t in trial_ids if required.get(t, 1) > 1]
    if four:
        known = histories or {}
        missing = [t for t in four if t not in known]
        full = {**known, **_histories(c, missing)} if missing else known
        four_eyes.refresh(c, {t: full[t] for t in four}, required)


def _check_verdict(verdict: str) -> None:
    if verdict not in VERDICTS:
        raise BadInput(f"expected approve or reject, got {verdict!r}", param="verdict",
                       value=verdict)


MAX_REVIEWER_CHARS = 100
"""Longest reviewer name stored [characters]."""

MAX_COMMENT_CHARS = 10_000
"""Longest comment stored [characters]: a page of text; every screen and table shows it."""


def _check_reviewer(reviewer) -> None:
    if not isinstance(reviewer, str) or not reviewer.strip():
        raise BadInput(f"must be a non-empty name, got {reviewer!r}", param="reviewer",
                       value=reviewer)
    _check_length(reviewer, MAX_REVIEWER_CHARS, "reviewer")


def _check_length(text: str | None, limit: int, param: str) -> None:
    """Refuse text longer than ``limit`` before anything is stored (the value in the error
    is its start: the whole of a 100 kB text would be carried into every message)."""
    if text is not None and len(text) > limit:
        raise BadInput(f"is {len(text):,} characters, at most {limit:,} are stored",
                       param=param, value=text[:40] + "...")


def _undoable(trial_id, standing: DecisionEvent | None, reviewer: str, expect: int | None,
              own: bool) -> DecisionEvent:
    """The standing decision an undo takes back, unless the undo must be refused."""
    if standing is None:
        raise BadInput(f"trial {trial_id}: no standing decision to undo", value=trial_id)
    if expect is not None and standing.id != expect:
        raise BadInput(f"trial {trial_id}: the decision to undo is no longer the standing "
                       f"one ({standing.verdict} by {standing.reviewer} at {standing.at} came "
                       "after it)", value=expect)
    if expect is None and own and standing.reviewer != reviewer:
        raise BadInput(f"trial {trial_id}: the standing decision is {standing.verdict} by "
                       f"{standing.reviewer} at {standing.at} (event {standing.id}), not "
                       "yours", value=trial_id, hint=Hint("event_id", "to take it back",
                                                          standing.id))
    return standing


def _check_group_undoable(g: DecisionGroup, reviewer: str) -> None:
    if g.verdict == "undo":
        raise BadInput(f"group {g.id}: is itself the undo of group {g.undoes}; decide again "
                       "instead", value=g.id)
    if g.undone_by is not None:
        raise BadInput(f"group {g.id}: already undone by group {g.undone_by}", value=g.id)
    if g.reviewer != reviewer:
        raise BadInput(f"group {g.id}: is {g.reviewer}'s ({g.verdict} of {g.count} trials at "
                       f"{g.at}), not {reviewer}'s; only its reviewer can undo it", value=g.id)


def _against(c: sqlite3.Connection, ids: list[int], verdict: str) -> int:
    """How many of ``ids`` ``verdict`` contradicts (approve failed / reject passed)."""
    contradicted = 0 if verdict == "approve" else 1
    n = 0
    for start in range(0, len(ids), CHUNK):
        chunk = ids[start:start + CHUNK]
        n += c.execute(f"SELECT count(*) FROM trials WHERE id IN "
                       f"({', '.join('?' * len(chunk))}) AND passed = ?",
                       [*chunk, contradicted]).fetchone()[0]
    return n


def _history(c: sqlite3.Connection, trial_id: int) -> list[DecisionEvent]:
    rows = c.execute(f"SELECT {_EVENT_COLUMNS} FROM decisions WHERE trial_id = ? "
                     "ORDER BY id", (trial_id,))
    return [DecisionEvent(*r) for r in rows.fetchall()]


def _histories(c: sqlite3.Connection, trial_ids: Sequence[int]
               ) -> dict[int, list[DecisionEvent]]:
    """The history of each of ``trial_ids`` (a trial without events: an empty list)."""
    out: dict[int, list[DecisionEvent]] = {int(t): [] for t in trial_ids}
    ids = list(out)
    for start in range(0, len(ids), CHUNK):
        chunk = ids[start:start + CHUNK]
        marks = ", ".join("?" * len(chunk))
        for r in c.execute(f"SELECT {_EVENT_COLUMNS} FROM decisions WHERE trial_id IN "
                           f"({marks}) ORDER BY id", chunk):
            out[r[1]].append(DecisionEvent(*r))
    return out
