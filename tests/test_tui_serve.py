"""``lim-tui --serve`` in a real headless Chromium: a colleague reviews a trial in a browser.

The server runs in its own process group (textual-serve starts one lim-tui per browser tab
under it); Playwright drives Debian's Chromium through the DevTools protocol (keys, a
screenshot) and downloads no browser of its own.
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tui_testdata import make_db

from lim.tui.main import build_parser, is_loopback, public_url, served_command

#: the server's first page, then the first bytes of the app (a Python start, the store, the
#: home screen): 10 s on a loaded 2-core machine
START_S = 90.0


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        if path := shutil.which(name):
            return path
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_listening(port: int, proc: subprocess.Popen, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        assert proc.poll() is None, f"the server exited: {proc.stderr.read()!r}"
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return
        except OSError:
            time.sleep(0.2)
    raise AssertionError(f"nothing listens on port {port} after {timeout_s} s")


def _wait_decision(db: Path, trial_id: int, timeout_s: float) -> tuple | None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        with sqlite3.connect(db) as c:
            row = c.execute("SELECT decision, reviewer FROM trials WHERE id = ?",
                            (trial_id,)).fetchone()
        if row[0] is not None:
            return row
        time.sleep(0.2)
    return None


def plot_pixels(png: Path) -> dict[str, int]:
    """Pixels of the review's plots in a screenshot of the page: per plot cell of the 2x2
    grid on the left two thirds (input top left, then dx, dy, dpsi), those of a trace.

    A trace is drawn in the theme's cyan (the outputs) or its purple (the input); text,
    frames and the background are grey.
    """
    from PIL import Image  # lazy: Pillow (matplotlib's), for this test only

    image = Image.open(png).convert("RGB")
    w, h = image.size
    top, bottom, right = int(0.12 * h), int(0.95 * h), int(0.67 * w)
    cells = {"input": (0, top, right // 2, (top + bottom) // 2),
             "dx": (right // 2, top, right, (top + bottom) // 2),
             "dy": (0, (top + bottom) // 2, right // 2, bottom),
             "dpsi": (right // 2, (top + bottom) // 2, right, bottom)}
    out = {}
    for name, box in cells.items():
        colours = image.crop(box).getcolors(maxcolors=1 << 20) or []
        out[name] = sum(n for n, (r, g, b) in colours
                        if (name != "input" and r < 150 and g > 150 and b > 150)
                        or (name == "input" and b > 200 and r > 100 and g < 150))
    histogram = image.getcolors(maxcolors=1 << 20) or []
    out["background_share_pct"] = round(100 * max(n for n, _ in histogram) / (w * h))
    return out


def test_serve_binds_to_loopback_by_default_and_serves_the_same_database():
    args = build_parser().parse_args(["--serve"])
    assert (args.host, args.port) == ("127.0.0.1", 8000)
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("10.1.2.3")
    assert not is_loopback("ship.example")
    words = shlex.split(served_command("rel/x y.db", "o'neil"))  # a shell command line
    assert words[1:] == ["-m", "lim.tui.main", "--db", os.path.abspath("rel/x y.db"),
                         "--reviewer", "o'neil"]
    assert public_url("127.0.0.1", 8123) == "http://127.0.0.1:8123"
    assert public_url("::1", 8123) == "http://[::1]:8123"
    assert "0.0.0.0" not in public_url("0.0.0.0", 8123)


def test_a_bad_port_is_one_line_and_exit_2(capsys):
    from lim.tui.main import main

    with pytest.raises(SystemExit) as stop:
        main(["--serve", "--port", "70000"])
    assert stop.value.code == 2
    assert capsys.readouterr().err.strip().count("\n") == 0


@pytest.mark.skipif(_chromium() is None, reason="no Chromium binary (apt-get install "
                                                 "chromium; .ci/run installs it)")
def test_a_trial_reviewed_in_chromium_is_stored_and_the_plots_are_drawn(tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api")
    db = tmp_path / "small.db"
    make_db(db)
    port = _free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "lim.tui.main", "--serve", "--port", str(port), "--db", str(db),
         "--reviewer", "web"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        start_new_session=True)
    try:
        _wait_listening(port, server, START_S)
        with sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=_chromium(),
                                         args=["--no-sandbox", "--disable-dev-shm-usage"])
            try:
                _review_in(browser, port, db, tmp_path)
            finally:
                browser.close()
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait()


def _review_in(browser, port: int, db: Path, tmp_path: Path) -> None:
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    # domcontentloaded: the page asks for a web font that an offline machine never gets
    page.goto(f"http://127.0.0.1:{port}/", wait_until="domcontentloaded")
    page.wait_for_selector("body.-first-byte", timeout=START_S * 1000)  # the app speaks
    page.click("#terminal")
    time.sleep(1.0)  # the home screen's table is filled after its first frame
    page.keyboard.press("Enter")  # review trial 1, as in the terminal
    time.sleep(2.0)  # the trial decoded and its plots drawn
    page.keyboard.press("a")  # trial 1 passed screening: approved without a question
    assert _wait_decision(db, 1, 30.0) == ("approve", "web")
    time.sleep(2.0)  # on to trial 2, plotted
    shot = tmp_path / "review.png"
    page.screenshot(path=str(shot))
    pixels = plot_pixels(shot)
    assert pixels["background_share_pct"] < 99, pixels  # not a blank page
    assert all(pixels[name] > 100 for name in ("input", "dx", "dy", "dpsi")), pixels


class _Recorded:
    """A stand-in for textual-serve's Server: records what it was given, serves nothing."""

    given: dict = {}

    def __init__(self, command, host, port, title, public_url):
        _Recorded.given = dict(command=command, host=host, port=port, public_url=public_url)

    def serve(self):
        pass


@pytest.mark.parametrize(("host", "warned"), [("127.0.0.1", False), ("0.0.0.0", True),
                                              ("192.168.1.20", True)])
def test_serving_beyond_loopback_warns_in_one_line(host, warned, monkeypatch, capsys,
                                                   tmp_path):
    textual_serve = pytest.importorskip("textual_serve.server")
    from lim.tui.main import main

    monkeypatch.setattr(textual_serve, "Server", _Recorded)
    assert main(["--serve", "--host", host, "--port", "8123", "--db",
                 str(tmp_path / "x.db"), "--reviewer", "ann"]) == 0
    err = capsys.readouterr().err
    assert _Recorded.given["host"] == host and _Recorded.given["port"] == 8123
    if warned:
        assert err.count("\n") == 1 and "no authentication" in err and "'ann'" in err
    else:
        assert err == ""
