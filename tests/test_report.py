"""lim-core report: one self-contained HTML file a reviewer can open offline and trust."""

from __future__ import annotations

import base64
import html
import json
import os
import re
import shutil
import struct
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from lim.core.base import version
from lim.core.cli.main import main
from lim.core.report import build_report, gather_report
from lim.core.report.stats import cohen_kappa, confusion, wilson_interval
from lim.data import Store

SMALL_BATCH = """
[campaign]
seeds = 3
[validation]
seeds = 2
"""
SCRIPT_COMMENT = "<script>alert('comment')</script> & more"
HOSTILE_REVIEWER = '<img src="x.png" onerror="alert(1)">'


def run(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    cap = capsys.readouterr()
    return code, cap.out, cap.err


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """A small batch campaign (fixed seeds), decisions by two reviewers, and its report."""
    tmp = tmp_path_factory.mktemp("report")
    cfg = tmp / "small.toml"
    cfg.write_text(SMALL_BATCH)
    db = tmp / "c.db"
    assert main(["batch", "--config", str(cfg), "--db", str(db), "-o", str(tmp / "m.json"),
                 "--json"]) == 0
    with Store.open(db, create=False) as store:
        rows = [r for r in store.trials.list() if r["channel"] != "both"]
        passed = [r["id"] for r in rows if r["passed"]]
        failed = [r["id"] for r in rows if not r["passed"]]
        # alice: rejects two trials that passed, approves three that failed, agrees on two
        for tid in passed[:2]:
            store.decisions.decide(tid, "reject", "alice")
        for tid in failed[:3]:
            store.decisions.decide(tid, "approve", "alice")
        store.decisions.decide(passed[2], "approve", "alice")
        store.decisions.decide(failed[3], "reject", "alice", SCRIPT_COMMENT)
        # a decision taken back does not count
        event = store.decisions.decide(failed[4], "approve", "alice")
        store.decisions.undo(failed[4], "alice", event_id=event.id)
        store.decisions.decide(failed[5], "reject", HOSTILE_REVIEWER, "fine <b>really</b>")
    out = tmp / "report.html"
    assert main(["report", "--db", str(db), "-o", str(out), "--mpc-duration", "120",
                 "--examples", "1", "--json"]) == 0
    return {"db": db, "html": out, "tmp": tmp}


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))


def _tags(text: str) -> list[tuple[str, dict]]:
    p = _Tags()
    p.feed(text)
    return p.tags


def _png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


# ------------------------------------------------------------------ the file

def test_the_report_is_one_file_with_nothing_outside_it(campaign):
    text = campaign["html"].read_text(encoding="utf-8")
    assert "http:" not in text and "https:" not in text and "url(" not in text
    tags = _tags(text)
    names = {t for t, _ in tags}
    assert not names & {"script", "link", "iframe", "object", "embed", "base", "form"}
    srcs = [a["src"] for t, a in tags if "src" in a]
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)
    assert all(a["href"].startswith("#") for _, a in tags if "href" in a)
    assert [p.name for p in campaign["tmp"].iterdir() if p.name.endswith(".tmp")] == []


def test_every_figure_is_an_embedded_png_that_decodes(campaign):
    text = campaign["html"].read_text(encoding="utf-8")
    images = [a for t, a in _tags(text) if t == "img"]
    # acceptance maps, examples, per model poles/steps/Bode, one figure per MPC scenario
    assert len(images) >= 3 + 6 + 3 * 3 + 4
    for a in images:
        w, h = _png_size(base64.b64decode(a["src"].split(",", 1)[1], validate=True))
        assert w > 100 and h > 100
        assert a.get("alt")


def test_stored_text_is_escaped_never_markup(campaign):
    text = campaign["html"].read_text(encoding="utf-8")
    assert "<script" not in text and "<b>really" not in text and 'onerror="' not in text
    assert html.escape(SCRIPT_COMMENT) in text
    assert html.escape(HOSTILE_REVIEWER) in text


def test_sections_show_the_campaign_as_stored(campaign):
    text = campaign["html"].read_text(encoding="utf-8")
    for anchor in ("summary", "design", "examples", "reviews", "models", "mpc"):
        assert f'id="{anchor}"' in text
    assert "(automatic)" in text            # the batch's auto-approval, labelled
    assert "Cohen" in text and "Wilson" in text
    assert "station_keeping" in text and "Not run" not in text
    lim = f"lim {version.__version__} (commit {version.commit()})"
    assert f"by {lim}.</p>" in text  # the header: the lim that made the report
    assert "<h3>Stored by</h3>" in text and f"Made by {lim}." in text


# ------------------------------------------------------------------ the data

def test_gathered_data_match_the_store(campaign):
    with Store.open(campaign["db"], create=False) as store:
        counts = store.trials.count_by_channel()
        data = gather_report(store, mpc=False, examples_per_channel=1)
    for ch in data["channels"]:
        assert sum(c["accepted"] for c in ch["cells"]) == counts[ch["name"]]["passed"]
        assert sum(c["trials"] for c in ch["cells"]) == counts[ch["name"]]["trials"]
        for c in ch["cells"]:
            assert c["ci_low"] <= c["share"] <= c["ci_high"]
        kinds = [e["kind"] for e in ch["examples"]]
        assert kinds.count("accepted") <= 1 and kinds.count("rejected") <= 1
        for e in ch["examples"]:
            assert e["passed"] == (e["kind"] == "accepted")
            assert len(e["t_s"]) <= 1000
    reviewers = {r["name"]: r for r in data["reviewers"]}
    alice = reviewers["alice"]
    # rows: screening passed/failed; columns: approved/rejected (the undone one is not there)
    assert alice["confusion"] == [[1, 2], [3, 1]]
    assert alice["kappa"] == pytest.approx(cohen_kappa(np.array([[1, 2], [3, 1]])))
    assert reviewers["auto"]["automatic"] and reviewers["auto"]["kappa"] is None
    assert reviewers[HOSTILE_REVIEWER]["confusion"] == [[0, 0], [0, 1]]
    assert {c["text"] for c in data["comments"]} == {SCRIPT_COMMENT, "fine <b>really</b>"}
    assert data["mpc"] == {"ran": False, "reason": "not asked for"}
    mimo = [m for m in data["models"] if m["kind"] == "mimo"][-1]
    assert mimo["detailed"] and mimo["steps"] and mimo["check_sets"]
    assert mimo["poles"]["unstable"] == 0
    # one lim stored every trial of the campaign (this process)
    assert [(s["software_version"], s["software_commit"], s["trials"])
            for s in data["meta"]["stored_by"]] == [(version.__version__, version.commit(),
                                                     sum(c["trials"] for c in counts.values()))]


def test_the_library_api_reports_progress_and_writes_the_file(campaign, tmp_path):
    calls = []
    with Store.open(campaign["db"], create=False) as store:
        data = gather_report(store, mpc=False, examples_per_channel=0,
                             progress=lambda *a: calls.append(a))
    doc = build_report(data, tmp_path / "r.html", progress=lambda *a: calls.append(a))
    assert {c[0] for c in calls} >= {"trials", "reviews", "models", "acceptance"}
    last = calls[-1]
    assert last[1] == last[2] == doc["figures"] > 0
    assert doc["bytes"] == (tmp_path / "r.html").stat().st_size
    assert os.listdir(tmp_path) == ["r.html"]


def test_wilson_and_kappa_known_values():
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1.959964**2 / (10 + 1.959964**2), rel=1e-6)
    lo, hi = wilson_interval(5, 10)
    assert lo == pytest.approx(1 - hi) and 0.5 - lo == pytest.approx(hi - 0.5)
    # Cohen's example: p_o = 0.7, p_e = 0.5
    assert cohen_kappa(np.array([[20, 5], [10, 15]])) == pytest.approx(0.4)
    assert cohen_kappa(confusion([(True, "approve")] * 4)) is None  # one class: undefined
    assert cohen_kappa(confusion([(True, "reject"), (False, "approve")])) == pytest.approx(-1)


# ------------------------------------------------------------------ bad input

def _refused(capsys, folder: Path, argv, needle: str):
    before = sorted(os.listdir(folder))
    code, out, err = run(capsys, "report", *argv)
    assert code == 2, err
    assert err.count("\n") == 1 and needle in err, err
    assert "Traceback" not in err
    assert sorted(os.listdir(folder)) == before


def test_output_into_a_missing_folder_is_refused(campaign, tmp_path, capsys):
    _refused(capsys, tmp_path, ["--db", str(campaign["db"]), "-o",
                                str(tmp_path / "nope" / "r.html")], "-o: folder")


def test_an_existing_file_is_kept_without_force(campaign, tmp_path, capsys):
    target = tmp_path / "r.html"
    target.write_text("mine")
    _refused(capsys, tmp_path, ["--db", str(campaign["db"]), "-o", str(target)],
             "use --force")
    assert target.read_text() == "mine"
    _refused(capsys, tmp_path, ["--db", str(campaign["db"]), "-o", str(tmp_path)],
             "is a directory")


def test_a_database_without_trials_is_refused(tmp_path, capsys):
    db = tmp_path / "empty.db"
    Store.open(db).close()
    _refused(capsys, tmp_path, ["--db", str(db), "-o", str(tmp_path / "r.html")],
             "no trials stored")
    _refused(capsys, tmp_path, ["--db", str(tmp_path / "missing.db"), "-o",
                                str(tmp_path / "r.html")], "no such database")


def test_an_mpc_run_shorter_than_the_horizon_is_refused(campaign, tmp_path, capsys):
    _refused(capsys, tmp_path, ["--db", str(campaign["db"]), "-o", str(tmp_path / "r.html"),
                                "--mpc-duration", "30"], "--mpc-duration: 30 s")


# ------------------------------------------------------------------ a real browser

CHECK_HEAD = """<script>window.__errors = [];
window.addEventListener('error', function (e) {
  window.__errors.push(String(e.message || (e.target && e.target.alt) || e.type)); }, true);
</script>"""
CHECK_TAIL = """<script>window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var bad = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); });
  var out = document.createElement('pre'); out.id = 'lim-check';
  out.textContent = JSON.stringify({images: imgs.length, shown: imgs.length - bad.length,
    bad: bad.map(function (i) { return i.alt; }), errors: window.__errors,
    end: !!document.getElementById('end')});
  document.body.appendChild(out); });
</script>"""


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        if path := shutil.which(name):
            return path
    return None


def _render(browser: str, page: Path, profile: Path) -> dict:
    text = page.read_text(encoding="utf-8")
    text = text.replace("<head>", "<head>" + CHECK_HEAD, 1).replace("</body>",
                                                                  CHECK_TAIL + "</body>", 1)
    checked = page.with_name("checked-" + page.name)
    checked.write_text(text, encoding="utf-8")
    proc = subprocess.run([browser, "--headless=new", "--disable-gpu", "--no-sandbox",
                           "--disable-dev-shm-usage", f"--user-data-dir={profile}",
                           "--virtual-time-budget=5000", "--dump-dom", checked.as_uri()],
                          capture_output=True, text=True, timeout=120)
    found = re.search(r'<pre id="lim-check">(.*?)</pre>', proc.stdout, re.S)
    assert found, f"no check result in the dumped page: {proc.stderr[-2000:]}"
    return json.loads(html.unescape(found.group(1)))


@pytest.mark.skipif(_chromium() is None, reason="no Chromium binary (apt-get install "
                                                 "chromium; .ci/run installs it)")
def test_a_real_browser_shows_every_figure_and_no_error(campaign, tmp_path):
    browser = _chromium()
    page = tmp_path / "report.html"
    shutil.copy(campaign["html"], page)
    result = _render(browser, page, tmp_path / "profile")
    n_images = len([t for t, _ in _tags(page.read_text(encoding="utf-8")) if t == "img"])
    assert result == {"images": n_images, "shown": n_images, "bad": [], "errors": [],
                      "end": True}
    # the check itself sees a figure that does not load
    broken = tmp_path / "broken.html"
    text = page.read_text(encoding="utf-8")
    broken.write_text(text.replace("base64,", "base64,AAAA", 1), encoding="utf-8")
    result = _render(browser, broken, tmp_path / "profile2")
    assert result["shown"] == n_images - 1 and len(result["bad"]) == 1 and result["errors"]


# ----------------------------------------------------------------- figures on paper

UNIT_LABEL = re.compile(r"^(\S+)(?: error)? \[(.*)\]$")


def _every_figure(data):
    """(what, Figure) for every figure the report draws of ``data``."""
    from lim.core.report import figures as F

    trial = F.TrialFigures()
    for c in data["channels"]:
        if (fig := F.acceptance_map_figure(c)) is not None:
            yield f"acceptance {c['name']}", fig
        for ex in c["examples"]:
            yield f"trial {ex['trial_id']}", trial.figure(ex)
    for m in data["models"]:
        if m["detailed"]:
            yield f"poles {m['id']}", F.pole_map_figure(m["poles"])
            if (fig := F.held_steps_figure(m["steps"])) is not None:
                yield f"held steps {m['id']}", fig
            yield f"bode {m['id']}", F.bode_magnitude_figure(
                m["bode"], m["input_names"], m["output_names"], m["excited"])
    for r in data["mpc"]["runs"]:
        yield f"mpc {r['scenario']}", F.mpc_run_figure(r)


def test_every_figure_prints_legibly_with_the_plants_units(campaign):
    """150 dpi, no text under 9 pt, nothing drawn outside the figure (a label or title cut
    off), and every axis naming an output or input carries that signal's declared unit."""
    from matplotlib.text import Text

    from lim.core.plant import load_plant
    from lim.core.report import figures as F

    with Store.open(campaign["db"], create=False) as store:
        data = gather_report(store, mpc_duration_s=120.0, examples_per_channel=1)
    info = load_plant(None).info()
    units = dict(zip(info.output_names, info.output_units, strict=True))
    units.update({n: info.unit_of(n) for n in info.input_names})
    units.update({f"d{n}": info.unit_of(n) for n in info.input_names})
    seen = set()
    labelled = 0
    for what, fig in _every_figure(data):
        seen.add(what.split()[0])
        assert fig.dpi == F.DPI == 150 and fig.get_figwidth() <= F.MAX_WIDTH_IN
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        page = fig.bbox.padded(1.0)  # a pixel of rounding
        drawn = fig.get_tightbbox(renderer).transformed(fig.dpi_scale_trans)
        assert page.x0 <= drawn.x0 and drawn.x1 <= page.x1 and page.y0 <= drawn.y0 \
            and drawn.y1 <= page.y1, f"{what}: something drawn outside the figure"
        placed = set(fig.texts).union(*(_placed_texts(ax) for ax in fig.axes))
        for t in fig.findobj(Text):
            if not (t.get_visible() and t.get_text().strip()):
                continue
            assert t.get_fontsize() >= 9.0, f"{what}: {t.get_text()!r} at {t.get_fontsize()} pt"
            if t not in placed:
                continue  # tick labels: matplotlib's tight box above holds those it draws
            box = t.get_window_extent(renderer)
            assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0 \
                and box.y1 <= page.y1, f"{what}: {t.get_text()!r} cut at the edge"
        for ax in fig.axes:
            for label in (ax.get_xlabel(), ax.get_ylabel()):
                m = UNIT_LABEL.match(label)
                if m and m.group(1) in units:
                    labelled += 1
                    allowed = {units[m.group(1)]} | ({"dB"} if what.startswith("bode") else set())
                    assert m.group(2) in allowed, f"{what}: {label!r}"
    assert seen == {"acceptance", "trial", "poles", "held", "bode", "mpc"}
    assert labelled > 30


def _placed_texts(ax) -> set:
    """The texts an axes places itself: labels, titles, its texts and its legend's."""
    texts = {ax.xaxis.label, ax.yaxis.label, ax.title, ax._left_title, ax._right_title,
             *ax.texts}
    if ax.get_legend():
        texts |= set(ax.get_legend().get_texts())
    return texts


def test_each_model_lists_its_trials_and_warns_when_an_approval_is_gone(campaign):
    """Alice rejected two trials the batch had approved and its models were estimated on:
    each model names its trials with their standing decisions, and warns of exactly those."""
    from lim.core.pipeline.workflow import model_from_row
    from lim.core.report.html import esc

    with Store.open(campaign["db"], create=False) as store:
        data = gather_report(store, mpc=False, examples_per_channel=0)
        rows = {r["id"]: r for r in store.trials.list()}
        provenance = {r["id"]: model_from_row(r).provenance for r in store.models.list()}
    page = campaign["html"].read_text(encoding="utf-8")
    warned = 0
    for m in data["models"]:
        used = {t["id"]: t for ts in m["trials"].values() for t in ts}
        assert set(provenance[m["id"]].get("trial_ids") or []) <= set(used)
        assert set(m["checked_ids"]) <= set(used) and m["trials"]["estimation"]
        for tid, t in used.items():
            assert (t["decision"], t["reviewer"]) == (rows[tid]["decision"],
                                                      rows[tid]["reviewer"])
        gone = sorted(tid for tid, t in used.items() if t["decision"] != "approve")
        named = sorted(int(re.match(r"trial (\d+)", w).group(1)) for w in m["trial_warnings"])
        assert named == gone
        for w in m["trial_warnings"]:
            assert "rejected by alice" in w and esc(w) in page
            warned += 1
    assert warned >= 2
    assert page.count("Estimated on ") == len(data["models"])


def test_figures_are_shown_at_their_printed_size(campaign):
    """A figure drawn at 150 dpi is shown 96 CSS pixels per inch, so its 9-pt text stays
    9 pt on screen and on paper, and no wider than a printed page."""
    tags = [a for t, a in _tags(campaign["html"].read_text(encoding="utf-8")) if t == "img"]
    assert tags
    for a in tags:
        png = base64.b64decode(a["src"].split(",", 1)[1])
        width_px, height_px = struct.unpack(">II", png[16:24])
        assert int(a["width"]) == round(width_px * 96 / 150) <= 7 * 96
        assert int(a["height"]) == round(height_px * 96 / 150)


@pytest.mark.skipif(_chromium() is None, reason="no Chromium binary (apt-get install "
                                                 "chromium; .ci/run installs it)")
def test_the_pdf_is_printed_from_the_same_html_with_every_figure(campaign, tmp_path):
    from lim.core.report.pdf import print_pdf

    text = campaign["html"].read_text(encoding="utf-8")
    assert "@media print" in text
    doc = print_pdf(campaign["html"], tmp_path / "r.pdf")
    pdf = (tmp_path / "r.pdf").read_bytes()
    assert doc["bytes"] == len(pdf) and pdf.startswith(b"%PDF-")
    pages = len(re.findall(rb"/Type\s*/Page(?![a-z])", pdf))
    images = len(re.findall(rb"/Subtype\s*/Image", pdf))
    n_figures = len([t for t, _ in _tags(text) if t == "img"])
    assert pages >= 1 + len(re.findall(r"<h2>", text)) - 1  # each section from a new page
    assert images == n_figures > 0
    assert sorted(os.listdir(tmp_path)) == ["r.pdf"]
