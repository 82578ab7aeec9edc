"""The tuner end to end in a real headless Chromium (Debian's, driven by Playwright).

`underwalk tune` runs as its own process on a free loopback port; the page is loaded,
a knot of the swing-knee constraint dragged with the mouse until the foot scuffs,
the status, the checks and the plots must change, the scenario is saved through the
page's download, and ``underwalk simulate`` on the saved file must print the numbers
the page shows, to the last digit.
"""

from __future__ import annotations

import json
import os
import selectors
import subprocess
import sys
import time
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"
if not Path(CHROMIUM).exists():
    pytest.skip(f"{CHROMIUM} is absent (Debian's chromium package; .ci/run installs it)", allow_module_level=True)
pytest.importorskip("playwright.sync_api", reason="the playwright Python package (the test extra) is not installed")
pytest.importorskip("starlette", reason="the tuner's server stack (pip install 'underwalk[tune]')")

from playwright.sync_api import sync_playwright  # noqa: E402

#: Chromium's flags on this machine (no sandbox as root, no network but loopback, docs/tuner.md)
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
#: a cold generated-code cache compiles the model first (minutes on a shared 2-core machine)
START_TIMEOUT_S = 600
WAIT_MS = 30_000


def start_tuner(scenario: str, *extra: str):
    """``underwalk tune SCENARIO --port 0``; returns (process, url) once it prints its address."""
    proc = subprocess.Popen([sys.executable, "-m", "underwalk", "tune", scenario, "--port", "0", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ))
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + START_TIMEOUT_S
    lines = []
    while time.monotonic() < deadline:
        if not sel.select(timeout=1.0):
            if proc.poll() is not None:
                break
            continue
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if " at http://" in line:
            url = line.split(" at ", 1)[1].split()[0]
            return proc, url
    proc.kill()
    raise AssertionError("underwalk tune did not print its address:\n" + "".join(lines))


@pytest.fixture(scope="module")
def tuner():
    proc, url = start_tuner("thesis-lagrange4")
    try:
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


def shown_numbers(page) -> dict:
    return page.evaluate("Object.fromEntries([...document.querySelectorAll('#numbers [data-key]')]"
                         ".map(td => [td.dataset.key, td.textContent]))")


def canvas(page, cid: str) -> str:
    return page.evaluate(f"document.getElementById('{cid}').toDataURL()")


def settled(page) -> None:
    """Wait until the last input's answer is on the page (run and checks drawn, or shown as an error)."""
    page.wait_for_function("window.tuner.lastSentSeq >= 1 && ((window.tuner.lastDrawnSeq >= window.tuner.lastSentSeq"
                           " && window.tuner.checksSeq >= window.tuner.lastSentSeq)"
                           " || Number(document.getElementById('status').dataset.errorSeq) >= window.tuner.lastSentSeq)",
                           timeout=WAIT_MS)


def test_drag_a_knot_save_and_reproduce(tuner, browser, tmp_path):
    page = browser.new_page(viewport={"width": 1500, "height": 1100}, accept_downloads=True)
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(tuner)
    settled(page)
    assert page.text_content("#status") == "foot_strike"
    before = shown_numbers(page)
    pics = {c: canvas(page, c) for c in ("plot-tau", "film", "plot-height", "cons-q4")}

    # drag the mid-step knot of the swing knee Phi4(q1) (q1 = 0, 0.3525 rad) down to about 0 rad
    x, y = page.evaluate("tuner.pointClientXY('q4', 1)")
    y0 = page.evaluate("(() => { const c = document.getElementById('cons-q4');"
                       " return c.getBoundingClientRect().top + c._map.Y(0.0); })()")
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x, y0, steps=12)
    page.mouse.up()
    settled(page)
    assert page.text_content("#status") == "scuff"
    assert "went below the ground" in page.text_content("#message")
    assert "below the ground before the strike region" in page.text_content("#checks")
    after = shown_numbers(page)
    assert after["t_end"] != before["t_end"]
    for c, old in pics.items():
        assert canvas(page, c) != old, f"{c} was not redrawn"
    knot = page.evaluate("window.tuner.tables.constraints.q4.points[1]")
    assert abs(knot[1]) < 0.03 and abs(knot[0]) < 0.01      # a pixel is about 2 mrad on this plot

    # save through the page's download and simulate the file with the command line
    with page.expect_download() as dl:
        page.click("#save")
    saved = tmp_path / dl.value.suggested_filename
    dl.value.save_as(saved)
    assert "[constraints.q4]" in saved.read_text()
    out = subprocess.run([sys.executable, "-m", "underwalk", "simulate", str(saved), "--json"], capture_output=True,
                         text=True, timeout=300, check=True)
    ref = json.loads(out.stdout)
    assert ref["status"] == after["status"] == "scuff"
    compared = 0
    for key, text in after.items():
        if key == "status":
            continue
        head, _, sub = key.partition(".")
        want = ref[head][sub] if sub else ref[head]
        if want is None:
            assert text == "–", key
        else:
            assert float(text) == want, key      # the page prints full precision: equal, not close
        compared += 1
    assert compared >= 8

    # undo goes back to the loaded constraints and their run
    page.click("#undo")
    settled(page)
    assert page.text_content("#status") == "foot_strike"
    assert shown_numbers(page)["t_end"] == before["t_end"]

    # a bad value is answered on the page, and the server keeps serving
    page.fill("#gain", "-3")
    settled(page)
    assert page.is_visible("#error") and "control.gain = -3" in page.text_content("#error")
    page.fill("#gain", "100")
    settled(page)
    assert not page.is_visible("#error") and shown_numbers(page)["t_end"] == before["t_end"]

    # two pins overlay
    page.click("#pin")
    page.fill("#dq1", "1.2")
    settled(page)
    page.click("#pin")
    assert page.text_content("#pins").count("pin ") == 2
    assert errors == []
    page.close()


def test_the_step_is_animated(tuner, browser):
    # the animation canvas redraws postures of the step over time (frames from the server's 'anim' list), and the
    # pause button stops it
    page = browser.new_page(viewport={"width": 1500, "height": 1100})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(tuner)
    settled(page)
    page.wait_for_function("Number(document.getElementById('anim').dataset.drawn || 0) >= 5", timeout=WAIT_MS)
    frames = {page.evaluate("document.getElementById('anim').dataset.frame")}
    for _ in range(10):
        page.wait_for_timeout(120)
        frames.add(page.evaluate("document.getElementById('anim').dataset.frame"))
    assert len(frames) >= 3, frames                     # ~16 frames a second: several in 1.2 s
    page.click("#anim-toggle")
    page.wait_for_timeout(100)
    n = page.evaluate("Number(document.getElementById('anim').dataset.drawn)")
    page.wait_for_timeout(500)
    assert page.evaluate("Number(document.getElementById('anim').dataset.drawn)") == n   # paused
    assert not errors, errors
    page.close()
