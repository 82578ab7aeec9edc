"""Benchmark: the live tuner, from an input event in the browser to the redrawn step.

Starts ``underwalk tune`` on a free loopback port, loads the page in Debian's headless
Chromium (Playwright) and makes 100 drags, each one pointer move, waiting for each
answer before the next (so every input is measured, none superseded). The page times
each input with ``performance.now()``: from the start of the input handler to

* ``draw``: every plot, the film strip, the checks and the numbers drawn (synchronous), and
* ``frame``: the next animation frame after that (the redraw on the screen),

and the server reports its own part (validation, simulation, payload). The checks of
``underwalk check`` follow each run in a second message; ``checks`` is the time from
the input to their redraw (the next input waits for them, so each is measured alone).

Rows:

1. ``thesis-lagrange4``, one step: drag the mid-step knot of the swing knee Phi4 up and down.
2. ``compass-gait``, 10 steps walked (``[walk] steps = 10``): drag the dq1 slider. The
   thesis's three-constraint gaits do not walk 10 steps (docs/reproduction.md: they end
   at a lift-off or a scuff within two steps), so the passive gait is the one that really
   computes and draws 10 steps per input.
3. ``thesis-lagrange4`` asked for 10 steps without stance checks: what the page costs when
   a walk is requested (it ends at the scuff of step 1).

Targets (issue 12): one step median <= 50 ms and 95th percentile <= 100 ms; 10 steps
median <= 150 ms. Run: ``python bench/bench_tune.py [--drags 100] [--json]``. Needs
``/usr/bin/chromium`` and the ``tune`` and ``test`` extras.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import selectors
import statistics
import subprocess
import sys
import time

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]


def start_tuner(scenario: str):
    proc = subprocess.Popen([sys.executable, "-m", "underwalk", "tune", scenario, "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ))
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline:
        if sel.select(timeout=1.0):
            line = proc.stdout.readline()
            if not line:
                break
            if " at http://" in line:
                return proc, line.split(" at ", 1)[1].split()[0]
        elif proc.poll() is not None:
            break
    proc.kill()
    raise SystemExit(f"underwalk tune {scenario} did not start")


def settle(page) -> None:
    page.wait_for_function("window.tuner.lastSentSeq >= 1 && window.tuner.lastDrawnSeq >= window.tuner.lastSentSeq"
                           " && window.tuner.latencies.length > 0"
                           " && window.tuner.latencies[window.tuner.latencies.length - 1].frame !== null"
                           " && window.tuner.checksSeq >= window.tuner.lastDrawnSeq",
                           timeout=60_000)


def drags(page, x: float, y: float, n: int, dx: float, dy: float) -> list[dict]:
    """n pointer moves of a held button around (x, y), each answered before the next."""
    start = page.evaluate("window.tuner.latencies.length")
    page.mouse.move(x, y)
    page.mouse.down()
    for i in range(n):
        k = (i % 10) + 1 if (i // 10) % 2 == 0 else 10 - (i % 10)      # 1..10, 10..1, ...: never the same pixel twice
        page.mouse.move(x + k * dx, y + k * dy)
        settle(page)
    page.mouse.up()
    recs = page.evaluate("window.tuner.latencies")[start:]
    return recs


def stats(recs: list[dict], name: str, target_median: float, target_p95: float | None) -> dict:
    def pct(vals, p):
        vals = sorted(vals)
        return vals[min(len(vals) - 1, int(round(p / 100 * (len(vals) - 1))))]

    out = {"row": name, "n": len(recs)}
    for key in ("draw", "frame", "server", "checks"):
        vals = [r[key] for r in recs if r.get(key) is not None]
        out[f"{key}_median_ms"] = statistics.median(vals) if vals else None
        out[f"{key}_p95_ms"] = pct(vals, 95) if vals else None
    out["target_median_ms"] = target_median
    out["target_p95_ms"] = target_p95
    ok = out["frame_median_ms"] <= target_median and (target_p95 is None or out["frame_p95_ms"] <= target_p95)
    out["verdict"] = "PASS" if ok else "MISS"
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--drags", type=int, default=100)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    rows = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        for scenario in ("thesis-lagrange4", "compass-gait"):
            proc, url = start_tuner(scenario)
            try:
                page = browser.new_page(viewport={"width": 1500, "height": 1100})
                page.goto(url)
                settle(page)
                if scenario == "thesis-lagrange4":
                    x, y = page.evaluate("tuner.pointClientXY('q4', 1)")
                    recs = drags(page, x, y, args.drags, 0.0, -1.0)
                    rows.append(stats(recs, "thesis-lagrange4, 1 step, drag a Phi4 knot", 50.0, 100.0))
                    page.fill("#steps", "10")
                    page.click("#check-stance")             # off: the walk goes on until the scuff
                    settle(page)
                    x, y = page.evaluate("tuner.pointClientXY('q4', 1)")
                    recs = drags(page, x, y, args.drags, 0.0, -1.0)
                    done = page.evaluate("window.tuner.lastRun.summary.steps_completed")
                    rows.append(stats(recs, f"thesis-lagrange4, 10 steps asked ({done} walked), drag a Phi4 knot",
                                      150.0, None))
                else:
                    page.fill("#steps", "10")
                    settle(page)
                    box = page.locator("#dq1-slider").bounding_box()
                    lo, hi = page.evaluate("[+document.getElementById('dq1-slider').min,"
                                           " +document.getElementById('dq1-slider').max]")
                    v = page.evaluate("window.tuner.tables.initial.dq[0]")
                    x = box["x"] + 8 + (v - lo) / (hi - lo) * (box["width"] - 16)   # the thumb's centre (16 px thumb)
                    recs = drags(page, x, box["y"] + box["height"] / 2, args.drags, 1.0, 0.0)
                    done = page.evaluate("window.tuner.lastRun.summary.steps_completed")
                    rows.append(stats(recs, f"compass-gait, 10 steps ({done} walked), drag the dq1 slider",
                                      150.0, None))
                page.close()
            finally:
                proc.terminate()
                proc.wait(timeout=20)
        browser.close()
    if args.json:
        print(json.dumps({"machine": platform.platform(), "cpus": os.cpu_count(), "rows": rows}, indent=1))
        return 0
    print(f"input event -> redrawn step, {args.drags} drags each, {platform.platform()}, {os.cpu_count()} cpus")
    print(f"{'row':62s} {'frame med':>9s} {'p95':>7s} {'draw med':>9s} {'p95':>7s} {'server med':>10s}"
          f" {'checks med':>10s}  target")
    for r in rows:
        tgt = f"<= {r['target_median_ms']:g}" + (f" / {r['target_p95_ms']:g}" if r["target_p95_ms"] else "")
        print(f"{r['row']:62s} {r['frame_median_ms']:9.1f} {r['frame_p95_ms']:7.1f} {r['draw_median_ms']:9.1f}"
              f" {r['draw_p95_ms']:7.1f} {r['server_median_ms']:10.1f}"
              f" {'-' if r['checks_median_ms'] is None else format(r['checks_median_ms'], '10.1f'):>10s}"
              f"  {tgt} ms  {r['verdict']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
