"""Render the document of :func:`lim.core.report.gather_report` as one HTML file.

Sections: summary, design grid and acceptance, example trials, reviewers against the
screening, models and their checks, MPC runs, notes. The file is written beside its target
and renamed into place, so a failure never leaves half a report, and an existing file is
replaced only when asked.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from lim.core.base import output_file
from lim.core.base.version import software_line
from lim.core.report import figures as F
from lim.core.report.gather import gather_report
from lim.core.report.html import esc, num, page, pct, short, table
from lim.core.report.html import img as _img

TITLE = "lim campaign report"


def keep(html: str) -> str:
    """A heading and its figure, kept on one printed page."""
    return f'<div class="keep">{html}</div>'


def img(png: bytes | None, alt: str) -> str:
    """An embedded figure of :mod:`lim.core.report.figures`, at its size in inches."""
    return _img(png, alt, F.DPI)


def check_output(path, overwrite: bool = False, protected=()) -> Path:
    """The report's path, refused (``output: ...``) when it is a folder, when its folder
    does not exist, when it is one of the ``protected`` databases or their companions, an
    SQLite database, or when it exists and ``overwrite`` is false
    (:func:`lim.core.base.output_file.check_output`)."""
    return output_file.check_output(path, overwrite=overwrite, protected=protected)


def write_report(store, path, *, overwrite: bool = False,
                 progress: Callable[[str, int, int], None] | None = None, **options) -> dict:
    """Gather the report of ``store`` and write it to ``path``: what ``lim-core report`` and
    the TUI's report key do.

    The path is checked first (:func:`check_output`), so a bad one costs no work; then
    :func:`lim.core.report.gather_report` (``**options``: ``mpc``, ``mpc_duration_s``,
    ``all_models``, ``examples_per_channel``, ``max_points``) and :func:`build_report`.
    ``progress(stage, done, total)`` follows both. Returns :func:`build_report`'s summary
    with ``elapsed_s`` the whole time, ``draw_s`` the drawing and writing, ``trials`` and
    ``mpc`` (whether the MPC scenarios ran).
    """
    t0 = time.perf_counter()
    check_output(path, overwrite, [store.path])
    data = gather_report(store, progress=progress, **options)
    doc = build_report(data, path, overwrite=overwrite, progress=progress,
                       protected=[store.path])
    return {**doc, "draw_s": doc["elapsed_s"], "elapsed_s": time.perf_counter() - t0,
            "trials": data["meta"]["trials"], "mpc": bool(data["mpc"].get("ran"))}


def build_report(data: dict, path, *, overwrite: bool = False,
                 progress: Callable[[str, int, int], None] | None = None,
                 protected=()) -> dict:
    """Write the report of ``data`` (:func:`lim.core.report.gather_report`) to ``path``.

    Parameters
    ----------
    data : dict
        The gathered document.
    path : str or path-like
        The HTML file.
    overwrite : bool
        Replace an existing file.
    progress : callable(stage, done, total), optional
        Called once per figure drawn.
    protected : iterable of paths
        The databases never to write over (the store the data came from).

    Returns
    -------
    dict
        ``path``, ``bytes``, ``figures`` (count), ``elapsed_s``.

    Raises
    ------
    BadInput
        ``path`` is refused by :func:`check_output`.
    """
    t0 = time.perf_counter()
    target = check_output(path, overwrite, protected)
    drawer = _Drawer(_count_figures(data), progress)
    sections = [("summary", "Summary", _summary(data)),
                ("design", "Design grid and acceptance", _design(data, drawer)),
                ("examples", "Example trials", _examples(data, drawer)),
                ("reviews", "Reviewers and screening", _reviews(data)),
                *([("four-eyes", "Four-eyes review", _four_eyes(data["four_eyes"]))]
                  if data.get("four_eyes") else []),
                ("models", "Models and their checks", _models(data, drawer)),
                ("mpc", "MPC in closed loop", _mpc(data, drawer))]
    if data.get("notes"):
        sections.append(("notes", "Notes", "<ul>" + "".join(
            f'<li class="warn">{esc(n)}</li>' for n in data["notes"]) + "</ul>"))
    meta = data["meta"]
    header = (f'<p class="muted">Database <code>{esc(meta["database"])}</code>, '
              f'{num(meta["trials"])} trials, generated {esc(meta["generated_at"])} by '
              f'{esc(software_line(meta["software_version"], meta["software_commit"]))}.</p>')
    text = page(TITLE, sections, header)
    output_file.write_atomic(target, lambda f: f.write(text.encode("utf-8")))
    return {"path": str(target), "bytes": target.stat().st_size, "figures": drawer.done,
            "elapsed_s": time.perf_counter() - t0}


class _Drawer:
    """Draws figures, counting them for the progress callback."""
    def __init__(self, total: int, progress):
        self.total, self.done, self.progress = total, 0, progress

    def __call__(self, stage: str, fn, *args) -> bytes | None:
        png = fn(*args)
        self.done += png is not None
        if self.progress:
            self.progress(stage, self.done, self.total)
        return png


def _count_figures(data: dict) -> int:
    n = sum(1 + len(c["examples"]) for c in data["channels"])
    n += sum(3 for m in data["models"] if m["detailed"])
    return n + len((data.get("mpc") or {}).get("runs") or [])


# ----------------------------------------------------------------- sections

def _summary(data: dict) -> str:
    rows = [[esc(c["name"]), num(c["trials"]), num(c["passed"]), pct(c["passed"] / c["trials"]),
             num(c["approved"]), num(c["rejected"]), num(c["pending"]),
             num(c["failed_simulations"])] for c in data["channels"]]
    out = table(["channel", "trials", "passed screening", "share", "approved", "rejected",
                 "pending", "failed simulations"], rows)
    meta = data["meta"]
    if meta["plants"]:
        out += "<h3>Plants</h3>" + table(["plant", "parameter hash", "trials"], [
            [esc(p["name"]), esc(p["hash"]), num(p["trials"])] for p in meta["plants"]], 2)
    if meta["campaigns"]:
        out += "<h3>Campaigns</h3>" + table(["id", "name", "plant", "created", "by"], [
            [num(c["id"]), esc(c["name"]), esc(c["plant_name"] or ""), esc(c["created_at"]),
             _by(c)] for c in meta["campaigns"]], 5)
    out += ("<h3>Stored by</h3><p>The lim that stored the trials: a change of lim (of its "
            "criteria, say) between trials shows here.</p>" + table(
                ["lim", "trials", "first trial"], [[_by(s), num(s["trials"]),
                                                   num(s["first_trial_id"])]
                                                  for s in meta["stored_by"]]))
    return out


def _by(row: dict) -> str:
    """The lim (version and commit) that wrote a stored row, escaped."""
    return esc(software_line(row.get("software_version"), row.get("software_commit")))


def _design(data: dict, draw: _Drawer) -> str:
    out = ['<p>Share of trials that passed screening in each cell of the design grid '
           '(input standard deviation by change period), with its Wilson 95 % interval; '
           'decisions recorded in the cell beside it.</p>']
    for c in data["channels"]:
        out.append(f"<h3>Channel {esc(c['name'])}</h3>")
        if not c["cells"]:
            out.append('<p class="muted">No designed trials (measured data only).</p>')
            continue
        out.append(img(draw("acceptance", F.acceptance_map, c),
                       f"acceptance map of channel {c['name']}"))
        unit = f" [{esc(c['std_unit'])}]" if c["std_unit"] else ""
        out.append(table([f"std{unit}", "period [s]", "trials", "passed", "share",
                          "95 % interval", "approved", "rejected"], [
            [short(x["std"]), short(x["period_s"]), num(x["trials"]), num(x["accepted"]),
             pct(x["share"]), f"{pct(x['ci_low'])} .. {pct(x['ci_high'])}",
             num(x["approved"]), num(x["rejected"])] for x in c["cells"]], 0))
        if c["failed_criteria"]:
            out.append("<p>Criteria failed (trials): " + ", ".join(
                f"<code>{esc(k)}</code> {num(v)}" for k, v in c["failed_criteria"].items())
                + "</p>")
    return "".join(out)


def _examples(data: dict, draw: _Drawer) -> str:
    out = ['<p>Accepted trials (passed screening; approved ones first) and rejected ones '
           '(failed screening; those a reviewer rejected first) per channel: inputs, output '
           'deviations with their limits (dashed: the peak limit, dotted: the least peak or '
           'the quiet level, dash-dot: circulation) and the trajectory against its '
           'reference.</p>']
    trial_figure = F.TrialFigures()  # one figure per layout, redrawn for every trial
    for c in data["channels"]:
        if not c["examples"]:
            continue
        out.append(f"<h3>Channel {esc(c['name'])}</h3>")
        for ex in c["examples"]:
            design = "" if ex["std"] is None else (
                f", std {short(ex['std'])}, period {short(ex['period_s'])} s, seed "
                f"{short(ex['seed'])}")
            decision = esc(ex["decision"] or "pending") + (
                f" by {esc(ex['reviewer'])}" if ex["reviewer"] else "")
            out.append(keep(f"<h4>{esc(ex['kind'])}: trial {num(ex['trial_id'])}{design} "
                            f"(decision: {decision})</h4>"
                            + img(draw("examples", trial_figure, ex),
                                  f"trial {ex['trial_id']} signals")))
            rows = [[f"<code>{esc(k['name'])}</code>", num(k["value"], 3) + (
                f" {esc(k['unit'])}" if k["unit"] else ""), esc(k["limit"]),
                '<span class="pass">pass</span>' if k["passed"]
                else '<span class="fail">FAIL</span>'] for k in ex["criteria"]]
            if ex["screening_failure"]:
                out.append(f'<p class="warn">Not screened: {esc(ex["screening_failure"])}</p>')
            if rows:
                out.append("<details><summary>criteria</summary>"
                           + table(["criterion", "value", "limit", "result"], rows, 1)
                           + "</details>")
    if len(out) == 1:
        out.append('<p class="muted">No trials to show.</p>')
    return "".join(out)


def _confusion(m: list[list[int]]) -> str:
    return table(["", "approved", "rejected"], [
        ["passed", num(m[0][0]), num(m[0][1])], ["failed", num(m[1][0]), num(m[1][1])]],
        1, "cm")


def _reviews(data: dict) -> str:
    revs = data["reviewers"]
    if not revs:
        return '<p class="muted">No decisions recorded yet.</p>'
    out = ['<p>Each reviewer\'s own standing decisions (their latest decision on a trial '
           'that no undo cancelled) against the automatic screening: the confusion matrix, '
           'the share of agreement (passed and approved, failed and rejected) and Cohen\'s '
           'kappa (agreement beyond chance; undefined when both sides used one class only, '
           'e.g. a reviewer who approved only trials that passed).</p>']
    rows = []
    for r in revs:
        name = esc(r["name"]) + (' <span class="muted">(automatic)</span>'
                                 if r["automatic"] else "")
        kappa = "undefined" if r["kappa"] is None else num(r["kappa"], 3)
        rows.append([name, num(r["decided"]), _confusion(r["confusion"]),
                     pct(r["agreement"]), kappa])
    out.append(table(["reviewer", "trials decided", "confusion (screening x decision)",
                      "agreement", "Cohen's kappa"], rows, 1))
    comments = data["comments"]
    if comments:
        shown = comments[:200]
        out.append(f"<h3>Comments ({num(len(comments))}, newest first"
                   f"{', first 200' if len(comments) > 200 else ''})</h3>")
        out.append(table(["trial", "reviewer", "at", "event", "comment"], [
            [num(c["trial_id"]), esc(c["reviewer"]), esc(c["at"]),
             esc(c["event"] + (f" {c['verdict']}" if c["verdict"] else "")),
             esc(c["text"])] for c in shown], 0))
    return "".join(out)


def _four_eyes(d: dict) -> str:
    """The two reviewers' agreement: kappa overall, per channel and per failing criterion,
    the cells of most disagreement and the queue."""
    status = ", ".join(f"{num(v)} {esc(k)}" for k, v in d["status"].items())
    out = [f"<p>{num(d['trials'])} trials need two independent reviewers ({status}); "
           f"{num(d['pairs'])} have both decisions. Cohen's kappa of the two reviewers' "
           "verdicts (agreement beyond chance), per channel and per criterion the trials "
           "failed (<code>(passed)</code>: none); <code>lim-core agreement</code> prints "
           "the same.</p>"]
    for title, part in (("overall", {"all trials": d["overall"]}),
                        ("channel", d["by_channel"]), ("failing criterion", d["by_criterion"])):
        rows = []
        for name, k in part.items():
            (aa, ar), (ra, rr) = k["table"]
            kappa = "undefined" if k["kappa"] is None else num(k["kappa"], 3)
            rows.append([esc(name), num(k["pairs"]), kappa, pct(k["observed"]), num(aa),
                         num(ar), num(ra), num(rr)])
        out.append(table([title, "pairs", "Cohen's kappa", "agreement", "both approve",
                          "first only approves", "second only approves", "both reject"],
                         rows, 1))
    if d["disagree_most"]:
        out.append("<h3>Where they disagree most</h3>")
        out.append(table(["channel", "criterion", "disagreements", "pairs"], [
            [esc(c["channel"]), esc(c["criterion"]), num(c["disagreements"]),
             num(c["pairs"])] for c in d["disagree_most"]], 2))
    queue = d["queue"]
    out.append(f"<p>Disagreement queue: {num(len(queue))} disputed trials"
               + (f" ({esc(id_ranges(queue))}), for a third reviewer or a joint decision."
                  if queue else ".") + "</p>")
    return "".join(out)


def _fit_table(model: dict, checks: dict) -> str:
    names = model["output_names"]
    ks = checks.get("kstep") or {}
    horizons = sorted(ks, key=float)
    header = ["output", "from rest pooled", "from rest worst"] + \
        [f"{h} s ahead pooled" for h in horizons] + ["x0 estimated (compare)"]
    rows = []
    for o in names:
        fr = checks.get("from_rest") or {}
        worst_id = (fr.get("worst_trial") or {}).get(o)
        row = [esc(o), num((fr.get("pooled") or {}).get(o), 1, " %"),
               num((fr.get("worst") or {}).get(o), 1, " %")
               + (f" (trial {num(worst_id)})" if isinstance(worst_id, int) else "")]
        row += [num((ks[h].get("pooled") or {}).get(o), 1, " %") for h in horizons]
        row.append(num(((checks.get("compare_x0_estimated") or {}).get("pooled") or {}).get(o),
                       1, " %"))
        rows.append(row)
    out = table(header, rows)
    per_output = [(ch, o, times or {}) for ch, per in (checks.get("step_errors") or {}).items()
                  for o, times in (per or {}).items()]
    if per_output:
        times = sorted({t for _, _, ts in per_output for t in ts}, key=float)
        out += table(["step of", "output"] + [f"|error| at {esc(t)} s" for t in times],
                     [[esc(ch), esc(o)] + [num(ts.get(t), 1, " %") for t in times]
                      for ch, o, ts in per_output], 2)
    return out


def _models(data: dict, draw: _Drawer) -> str:
    models = data["models"]
    if not models:
        return '<p class="muted">No model stored yet (lim-core identify or batch).</p>'
    out = [table(["id", "kind", "channel", "order", "Ts [s]", "method", "trials", "largest "
                  "non-integrator pole", "unstable poles", "created"], [
        [num(m["id"]), esc(m["kind"]), esc(m["channel"] or "all"), num(m["order"]),
         num(m["ts_s"], 3), esc(m["method"] or ""), num(m["trials_used"]),
         num(m["poles"]["max_non_integrator"], 4), num(m["poles"]["unstable"]),
         esc(m["created_at"])] for m in models], 0)]
    out.append("<p>Fits are MATLAB <code>compare</code>'s "
               "<code>100 (1 - ||y - yhat|| / ||y - mean y||)</code> per output: from rest "
               "(x0 = 0), k steps ahead with a moving-horizon observer, and, never quoted "
               "alone, with the initial state estimated. '-' marks an output the model does "
               "not excite.</p>")
    for m in models:
        what = f"channel {esc(m['channel'])}" if m["channel"] else "MIMO"
        out.append(f"<h3>Model {num(m['id'])}: {esc(m['kind'])}, {what}, order "
                   f"{num(m['order'])}</h3>")
        out.append(f'<p class="muted">Made by {_by(m)}.</p>')
        out.append(_model_trials(m))
        if m.get("order_reason"):
            out.append(f'<p class="muted">Order: {esc(m["order_reason"])}</p>')
        if m.get("simo_model_ids"):
            out.append("<p>Merged from channel models " + ", ".join(
                f"{esc(ch)}: {esc(i)}" for ch, i in m["simo_model_ids"].items()) + ".</p>")
        for s in m["check_sets"]:
            c = s["checks"]
            trials = f", {num(c.get('trials'))} trials" if c.get("trials") else ""
            out.append(f"<h4>{esc(s['label'])}{trials}</h4>" + _fit_table(m, c))
            for w in c.get("warnings") or []:
                out.append(f'<p class="warn">{esc(w)}</p>')
        if not m["check_sets"]:
            out.append('<p class="muted">No checks stored (lim-core validate adds them).</p>')
        if not m["detailed"]:
            out.append('<p class="muted">Figures only for the newest models (lim-core report '
                       '--all-models draws every one).</p>')
            continue
        out.append(keep("<h4>Poles</h4>" + img(draw("models", F.pole_map, m["poles"]),
                                               f"poles of model {m['id']}")))
        png = draw("models", F.held_steps, m.get("steps") or [])
        out.append(keep("<h4>Held steps, model against the plant</h4>"
                        + img(png, f"held steps of model {m['id']}")))
        if m.get("steps_note"):
            out.append(f'<p class="warn">{esc(m["steps_note"])}</p>')
        out.append(keep("<h4>Frequency response (magnitude)</h4>" + img(
            draw("models", F.bode_magnitude, m["bode"], m["input_names"], m["output_names"],
                 m["excited"]), f"frequency response of model {m['id']}")))
    return "".join(out)


def _model_trials(m: dict) -> str:
    """The trials a model was estimated and checked on, who approved them, and a warning
    for each whose approval no longer stands."""
    trials = m.get("trials") or {}
    out = []
    for role, what in (("estimation", "Estimated on"), ("check", "Checked on")):
        ts = trials.get(role) or []
        if not ts:
            continue
        by: dict[str, int] = {}
        for t in ts:
            key = (f"approved by {t['reviewer']}" if t["decision"] == "approve"
                   else {"reject": "rejected", None: "pending"}.get(t["decision"],
                                                                   str(t["decision"])))
            by[key] = by.get(key, 0) + 1
        who = "; ".join(f"{esc(k)}: {num(v)}" for k, v in by.items())
        out.append(f"<p>{what} {num(len(ts))} trials ({who}): "
                   f"{esc(id_ranges([t['id'] for t in ts]))}.</p>")
    for w in m.get("trial_warnings") or []:
        out.append(f'<p class="warn">Warning: {esc(w)}; the model still rests on it.</p>')
    return "".join(out)


def id_ranges(ids) -> str:
    """Trial ids as ranges: ``1-4, 7, 9-10``."""
    out: list[tuple[int, int]] = []
    for i in sorted(set(ids)):
        if out and out[-1][1] == i - 1:
            out[-1] = (out[-1][0], i)
        else:
            out.append((i, i))
    return ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in out)


def _mpc(data: dict, draw: _Drawer) -> str:
    doc = data.get("mpc") or {}
    if not doc.get("ran"):
        return f'<p class="muted">Not run: {esc(doc.get("reason", "not asked for"))}.</p>'
    runs = doc["runs"]
    out = [f"<p>The built-in scenarios with the MPC on model {num(doc['model_id'])} driving "
           "the nonlinear plant. RMS and mean error after each event's transient (the mean "
           "is the steady offset); settling to within the scenario's band after a step.</p>",
           _mpc_tracking(runs), _mpc_settling(runs), _mpc_notes(runs)]
    for r in runs:
        out.append(keep(f"<h3>{esc(r['scenario'])}</h3><p>{esc(r['description'])}"
                        f"{'' if not r['reason'] else ' — ' + esc(r['reason'])}</p>"
                        + img(draw("mpc", F.mpc_run, r), f"MPC run {r['scenario']}")))
    return "".join(out)


def _mpc_tracking(runs: list[dict]) -> str:
    outs = runs[0]["outputs"]
    ok, bad = '<span class="pass">yes</span>', '<span class="fail">NO</span>'
    header = ["scenario", "stable", "tracked"] + \
        [f"RMS {esc(o['name'])} [{esc(o['unit'])}]" for o in outs] + \
        [f"mean {esc(o['name'])} [{esc(o['unit'])}]" for o in outs]
    rows = [[esc(r["scenario"]), ok if r["stable"] else bad, ok if r["tracked"] else bad]
            + [num(o["rms"], 3) for o in r["outputs"]]
            + [_signed(o["mean"]) for o in r["outputs"]] for r in runs]
    return "<h4>Tracking error</h4>" + table(header, rows)


def _mpc_settling(runs: list[dict]) -> str:
    outs = runs[0]["outputs"]
    inputs = [(i["name"], i["unit"]) for i in runs[0]["limits"]]
    header = ["scenario"] + [f"settle {esc(o['name'])} [s]" for o in outs] + \
        [f"QP excess {esc(n)} [{esc(u)}]" for n, u in inputs] + ["QP p50 / p99 [ms]",
                                                                 "wall [s]"]
    rows = [[esc(r["scenario"])] + [_settle(o) for o in r["outputs"]]
            + [_sci(r.get("qp_excess", {}).get(n)) for n, _ in inputs]
            + [f"{num(r['qp']['median_ms'], 2)} / {num(r['qp']['p99_ms'], 2)}",
               num(r["wall_s"], 2)] for r in runs]
    return "<h4>Settling and the constraints</h4>" + table(header, rows)


def _settle(o: dict) -> str:
    if o["settling_s"] is not None:
        return num(o["settling_s"], 1)
    note = o.get("settling_note") or ""
    short_note = "no step" if note.startswith("no step") else "not settled"
    return f'<span class="muted" title="{esc(note)}">{short_note}</span>'


def _mpc_notes(runs: list[dict]) -> str:
    """The offset a non-square loop can reach, the settling notes, the hard check."""
    out = ['<ul class="legend">']
    offset = runs[0].get("offset") or {}
    if offset:
        words = offset["note"].split("; measured")[0]
        out.append(f"<li>Offset: {esc(words)}; the mean errors above are the measured "
                   "offsets.</li>")
    notes = dict.fromkeys(o["settling_note"] for r in runs for o in r["outputs"]
                          if o.get("settling_note") and o["settling_note"].startswith("no"))
    for n in notes:
        out.append(f"<li>'no step': {esc(n)}.</li>")
    for r in runs:
        for o in r["outputs"]:
            if o.get("settling_note") and not o["settling_note"].startswith("no step"):
                out.append(f"<li>{esc(r['scenario'])}, {esc(o['name'])}: "
                           f"{esc(o['settling_note'])}.</li>")
    hard = sum(r["hard_violations"] for r in runs)
    out.append(f'<li{" class=fail" if hard else ""}>QP excess: how far the QP\'s move lay '
               "outside the hard command limits (band, rate) before it was projected on "
               "them. The applied commands are projected, so they break no hard limit by "
               f"construction: {num(hard)} samples outside in all runs (a check).</li>")
    return "".join(out) + "</ul>"


def _signed(v) -> str:
    return "-" if v is None else f"{v:+.3g}"


def _sci(v) -> str:
    """A small figure with its magnitude: ``4.7e-05``, ``0``."""
    return "-" if v is None else "0" if v == 0 else f"{v:.2g}"
