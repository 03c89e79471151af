"""Browser benchmark of the web app (issue 5, §4); not a test.

Measures, in headless Chromium (Debian's ``/usr/bin/chromium``, WebGL on SwiftShader):

* **run → playing**: from pressing Run on the 12 s helix with SMC to the animation
  playing (the first frame after frame 0 drawn by the clientside player), timed in the
  page with ``performance.now()``; the first run of the server process and later ones.
* **slider update**: from a key press on a kinematics slider to the new tip position
  in the page, and to the 3D figure redrawn (Plotly ``afterplot``).
* **N change**: from setting the number of sections (3, 4, 5, each the first time) to
  the new sliders, cable table and 3D figure on the page; then run → playing of a
  first step simulation with N = 5.
* **playback**: frames drawn per second while playing.

Targets: run → playing ≤ 3 s, slider ≤ 100 ms, N change ≤ 2 s. Run::

    PYTHONPATH=src .venv/bin/python benchmarks/bench_app.py [--json out.json] [--shots DIR]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import sys
import time

TARGETS = {"run_to_playing_s": 3.0, "slider_update_ms": 100.0, "n_change_s": 2.0}
CHROMIUM = os.environ.get("HRCR_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
        "--ignore-gpu-blocklist"]

_RUN_JS = """async (old) => {
  const t0 = performance.now();
  let resp = null;
  const obs = new PerformanceObserver((l) => {
    for (const e of l.getEntries())
      if (e.name.includes('_dash-update-component') && e.transferSize > 20000)
        resp = e.responseEnd;
  });
  obs.observe({entryTypes: ['resource']});
  document.getElementById('run-btn').click();
  while (true) {
    const s = window.hrcr.state();
    if (s.run && s.run !== old && s.firstPlayAt !== null) {
      obs.disconnect();
      return [(s.firstPlayAt - t0) / 1000, resp === null ? null : (resp - t0) / 1000];
    }
    const m = document.querySelector('#message [role=alert]');
    if (m) throw new Error(m.innerText);
    if (performance.now() - t0 > 60000) throw new Error('timeout');
    await new Promise(r => setTimeout(r, 5));
  }
}"""

_SLIDER_JS = """async (key) => {
  const gd = document.querySelector('#kin-graph .js-plotly-plot');
  const tip = document.getElementById('kin-tip');
  const before = tip.innerText;
  let plotted = null;
  const onPlot = () => { plotted = performance.now(); };
  gd.on('plotly_afterplot', onPlot);
  const thumb = document.querySelector('#kin-sliders [role=slider]');
  thumb.focus();
  const t0 = performance.now();
  thumb.dispatchEvent(new KeyboardEvent('keydown', {key: key, bubbles: true}));
  let text = null;
  while (true) {
    if (text === null && tip.innerText !== before) text = performance.now();
    if (text !== null && plotted !== null) break;
    if (performance.now() - t0 > 10000) throw new Error('timeout');
    await new Promise(r => setTimeout(r, 1));
  }
  gd.removeListener('plotly_afterplot', onPlot);
  return [text - t0, plotted - t0];
}"""

_N_JS = """async (n) => {
  const inp = document.getElementById('robot-n');
  const gd = document.querySelector('#kin-graph .js-plotly-plot');
  let plotted = null;
  const onPlot = () => { plotted = performance.now(); };
  gd.on('plotly_afterplot', onPlot);
  const setter = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, 'value').set;
  const t0 = performance.now();
  setter.call(inp, String(n));
  inp.dispatchEvent(new Event('input', {bubbles: true}));
  inp.dispatchEvent(new KeyboardEvent('keydown', {key: 'Enter', bubbles: true}));
  inp.dispatchEvent(new Event('change', {bubbles: true}));
  inp.blur();
  while (true) {
    const ok = document.querySelectorAll('#kin-sliders [role=slider]').length === 2 * n &&
      document.querySelectorAll('#kin-cables tbody tr').length === n && plotted !== null &&
      gd.data.length && gd.layout.annotations.length === n;
    if (ok) break;
    if (performance.now() - t0 > 30000) throw new Error('timeout');
    await new Promise(r => setTimeout(r, 2));
  }
  gd.removeListener('plotly_afterplot', onPlot);
  return (performance.now() - t0) / 1000;
}"""


def _choose(pg, dropdown_id: str, option: str) -> None:
    pg.click(f"#{dropdown_id}")
    pg.get_by_role("option", name=option, exact=True).click()
    if pg.get_attribute(f"#{dropdown_id}", "aria-expanded") == "true":
        pg.keyboard.press("Escape")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the numbers to this file")
    ap.add_argument("--shots", help="folder for screenshots")
    ap.add_argument("--runs", type=int, default=3, help="helix runs (default 3)")
    args = ap.parse_args(argv)

    from playwright.sync_api import sync_playwright

    from hrcr.app.server import serve_in_thread
    from hrcr.scenario import builtin_scenarios

    logging.getLogger("werkzeug").setLevel(logging.WARNING)
    scenario = "helix" if "helix" in builtin_scenarios() else "step"
    t_start = time.perf_counter()
    url, stop = serve_in_thread()
    out: dict = {"scenario": scenario, "cpus": os.cpu_count(),
                 "load_avg": os.getloadavg()[0]}
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
            pg = browser.new_page(viewport={"width": 1400, "height": 1000})
            pg.set_default_timeout(60_000)
            pg.goto(url)
            pg.wait_for_selector("#robot-3d .js-plotly-plot")
            out["page_load_s"] = time.perf_counter() - t_start
            _choose(pg, "scenario", scenario)
            _choose(pg, "controller", "SMC (sliding mode)")
            runs, responses = [], []
            for _ in range(args.runs):
                old = pg.evaluate("window.hrcr.state().run")
                total, resp = pg.evaluate(_RUN_JS, old)
                runs.append(total)
                responses.append(resp)
                pg.wait_for_timeout(1500)
                st = pg.evaluate("window.hrcr.state()")
            out["run_to_playing_s"] = {"first": runs[0], "later": runs[1:],
                                       "median_later": statistics.median(runs[1:] or runs),
                                       "server_response_s": responses}
            # playback rate over 3 s
            a = pg.evaluate("window.hrcr.state()")
            t0 = time.perf_counter()
            pg.wait_for_timeout(3000)
            b = pg.evaluate("window.hrcr.state()")
            out["playback_draws_per_s"] = (b["drawn"] - a["drawn"]) / (time.perf_counter() - t0)
            out["frames"] = st["n_frames"]
            if args.shots:
                os.makedirs(args.shots, exist_ok=True)
                pg.screenshot(path=os.path.join(args.shots, "simulation.png"), full_page=True)

            pg.get_by_label("Kinematics").check()
            pg.wait_for_function("document.querySelector('#kin-tip').innerText.includes('tip')")
            pg.wait_for_timeout(500)
            text_ms, plot_ms = [], []
            for k in range(12):
                t, q = pg.evaluate(_SLIDER_JS, "ArrowRight" if k % 2 == 0 else "ArrowLeft")
                text_ms.append(t)
                plot_ms.append(q)
                pg.wait_for_timeout(100)
            out["slider_update_ms"] = {"text_median": statistics.median(text_ms),
                                       "text_max": max(text_ms),
                                       "redrawn_median": statistics.median(plot_ms),
                                       "redrawn_max": max(plot_ms)}
            out["n_change_s"] = {str(n): pg.evaluate(_N_JS, n) for n in (3, 4, 5)}
            if args.shots:
                pg.screenshot(path=os.path.join(args.shots, "kinematics.png"), full_page=True)
            # a first simulation with N = 5 (the step, its targets repeated per section)
            pg.get_by_label("Simulation").check()
            _choose(pg, "scenario", "step")
            old = pg.evaluate("window.hrcr.state().run")
            out["run_to_playing_step_n5_s"] = pg.evaluate(_RUN_JS, old)[0]
            browser.close()
    finally:
        stop()
    ok = {
        "run_to_playing_s": out["run_to_playing_s"]["first"] <= TARGETS["run_to_playing_s"],
        "slider_update_ms": out["slider_update_ms"]["redrawn_median"]
        <= TARGETS["slider_update_ms"],
        "n_change_s": max(out["n_change_s"].values()) <= TARGETS["n_change_s"],
    }
    out["targets"] = TARGETS
    out["within_target"] = ok
    text = json.dumps(out, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(text + "\n")
    return 0 if all(ok.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
