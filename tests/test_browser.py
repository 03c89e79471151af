"""End to end: the web app in headless Chromium (issue 5, §3).

Needs Debian's ``chromium`` (``/usr/bin/chromium``, or ``HRCR_CHROMIUM``) and the
``playwright`` Python package (its driver only: no downloaded browser). WebGL runs on
SwiftShader. Without them the tests skip with the reason; with ``HRCR_BROWSER_TESTS=1``
(set by ``.ci/run``) they are required and fail instead.
"""

from __future__ import annotations

import io
import logging
import os
import shutil

import pytest

pytestmark = pytest.mark.browser

REQUIRED = os.environ.get("HRCR_BROWSER_TESTS") == "1"
CHROMIUM = os.environ.get("HRCR_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
        "--ignore-gpu-blocklist"]


def _missing() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright package is not installed (pip install 'hrcr[browser]')"
    try:
        import dash  # noqa: F401
        import plotly  # noqa: F401
    except ImportError:
        return "the app extra is not installed (pip install 'hrcr[app]')"
    if not (os.path.exists(CHROMIUM) or shutil.which(CHROMIUM)):
        return f"no Chromium at {CHROMIUM} (apt-get install chromium)"
    return None


@pytest.fixture(scope="module")
def page():
    why = _missing()
    if why:
        if REQUIRED:
            pytest.fail(f"HRCR_BROWSER_TESTS=1 but {why}")
        pytest.skip(why)
    from playwright.sync_api import sync_playwright

    from hrcr.app.server import serve_in_thread

    logging.getLogger("werkzeug").setLevel(logging.WARNING)
    url, stop = serve_in_thread()
    errors: list[str] = []
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
            pg = browser.new_page(viewport={"width": 1400, "height": 1000})
            pg.on("pageerror", lambda e: errors.append(str(e)))
            pg.set_default_timeout(120_000)  # a loaded 2-core machine is slow
            pg.goto(url)
            pg.wait_for_selector("#robot-3d .js-plotly-plot")
            pg.page_errors = errors
            yield pg
            browser.close()
    finally:
        stop()


def _press_until(pg, selector: str, keys: list[str], condition: str, arg=None) -> None:
    """Focus the first element matching *selector*, press *keys*, until *condition* holds.

    A Dash slider may be re-rendered right after a callback (a pause, a mode switch) and
    the focused element replaced, so a key press is sometimes lost: focus the current
    element and press again (up to 10 times, 5 s each) before the final, long wait. What
    is tested is that the keys get there, not that the first press does.
    """
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    for _ in range(10):
        pg.locator(selector).first.focus()
        for key in keys:
            pg.keyboard.press(key)
        try:
            pg.wait_for_function(condition, arg=arg, timeout=5_000)
            return
        except PlaywrightTimeout:  # press again
            continue
    pg.wait_for_function(condition, arg=arg)


def _choose(pg, dropdown_id: str, option: str) -> None:
    pg.click(f"#{dropdown_id}")
    pg.get_by_role("option", name=option, exact=True).click()
    if pg.get_attribute(f"#{dropdown_id}", "aria-expanded") == "true":
        pg.keyboard.press("Escape")
    pg.wait_for_function(
        "(id) => document.getElementById(id).getAttribute('aria-expanded') !== 'true'",
        arg=dropdown_id)
    assert option in pg.inner_text(f"#{dropdown_id}")


def _not_blank(png: bytes) -> None:
    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    bg = np.median(img.reshape(-1, 3), axis=0)
    drawn = np.abs(img - bg).sum(-1) > 60
    assert drawn.mean() > 0.003, f"only {drawn.mean():.2%} of the pixels differ from the background"
    # the backbone of section 1 (#1f77b4) is on the canvas: WebGL drew the robot
    blue = (np.abs(img - np.array([31, 119, 180])).sum(-1) < 60).sum()
    red = (np.abs(img - np.array([214, 39, 40])).sum(-1) < 60).sum()
    assert blue > 50 and red > 50, f"section colours missing (blue {blue}, red {red} pixels)"


def test_run_circle_with_smc(page):
    from hrcr.scenario import builtin_scenarios

    scenario = "circle" if "circle" in builtin_scenarios() else "step"
    _choose(page, "scenario", scenario)
    _choose(page, "controller", "SMC (sliding mode)")
    old = page.evaluate("window.hrcr.state().run")
    page.click("#run-btn")
    # generous: in a fresh environment the first run may include compiling the kernels
    page.wait_for_selector("#metrics-table", timeout=240_000)
    text = page.inner_text("#metrics-table")
    assert ("rms error" in text) if scenario == "circle" else ("overshoot" in text)
    page.wait_for_function(
        "(old) => { const s = window.hrcr.state(); return s.run && s.run !== old && "
        "s.frame >= 1; }", arg=old, timeout=240_000)
    assert page.evaluate("window.hrcr.state().playing")
    _not_blank(page.locator("#robot-3d").screenshot())
    # pause and scrub: the frame follows the slider, no round trip needed
    page.click("#play-btn")
    page.wait_for_function("!window.hrcr.state().playing")
    # frame 0 and its time label together (a retry goes to the end and back, so that the
    # slider changes again)
    _press_until(page, "#frame-slider [role=slider]", ["End", "Home"],
                 "window.hrcr.state().frame === 0 && document.querySelector('#anim-time')"
                 ".innerText.includes('t = 0.00 s')")
    # Dash drops the outputs of a callback call that a newer call supersedes, after the
    # first call drew its frame: the next call with the same slider value must still
    # return that frame's label (it returned "no update", and the label stayed behind
    # the frame in 2 of 6 CI runs)
    labels = page.evaluate("""() => {
        const dc = window.dash_clientside, run = window.hrcr.state().run;
        const call = (v) => {
            dc.callback_context = {triggered: [{prop_id: 'frame-slider.value', value: v}]};
            try { return window.hrcr.control(null, {run: run}, null, v, null, 'sim')[3]; }
            finally { delete dc.callback_context; }
        };
        return [call(3), call(3), window.hrcr.state().frame];
    }""")
    assert isinstance(labels[0], str) and labels[0].startswith("t = "), labels
    assert labels[1] == labels[0] and labels[2] == 3, labels
    assert not page.page_errors


def test_invalid_input_shows_a_message_and_the_server_keeps_serving(page):
    page.fill("#robot-length", "-0.5")
    page.keyboard.press("Enter")
    page.click("#run-btn")
    alert = page.locator("#message [role=alert]")
    alert.wait_for()
    assert "section length" in alert.inner_text() and "invalid" in alert.inner_text()
    page.fill("#robot-length", "0.5")
    page.keyboard.press("Enter")
    _choose(page, "scenario", "step")
    old = page.evaluate("window.hrcr.state().run")
    page.click("#run-btn")
    page.wait_for_function("(old) => window.hrcr.state().run !== old", arg=old)
    assert "simulated" in page.inner_text("#message")


def test_tension_mode_colours_the_cables_and_plots_the_tensions(page):
    page.locator("#act-mode input[value=tension]").check()
    page.wait_for_selector("#act-fields", state="visible")
    page.fill("#act-fmin", "1")
    page.keyboard.press("Enter")
    _choose(page, "scenario", "step")
    _choose(page, "controller", "PID (inverse dynamics)")
    old = page.evaluate("window.hrcr.state().run")
    page.click("#run-btn")
    page.wait_for_function(
        "(old) => { const s = window.hrcr.state(); return s.run && s.run !== old && "
        "s.tension && s.frame >= 1; }", arg=old, timeout=120_000)
    assert "tension actuation" in page.inner_text("#message")
    page.wait_for_selector("#tension-box", state="visible")
    page.wait_for_selector("#tension-graph .js-plotly-plot")
    names = page.evaluate("Array.from(document.querySelector('#tension-graph .js-plotly-plot')"
                          ".data, (d) => d.name)")
    assert "cable 1.1" in names and "cable 2.3" in names
    # the cable colours follow the tensions frame by frame (clientside)
    page.click("#play-btn")
    page.wait_for_function("!window.hrcr.state().playing")
    colours = """() => { const g = document.querySelector('#robot-3d .js-plotly-plot');
        const t = g.data.find((d) => d.name === 'cables (tension)');
        return Array.from(t.line.color); }"""
    _press_until(page, "#frame-slider [role=slider]", ["Home"],
                 "window.hrcr.state().frame === 0")
    c0 = page.evaluate(colours)
    page.keyboard.press("End")
    page.wait_for_function("(F) => window.hrcr.state().frame === F - 1",
                           arg=page.evaluate("window.hrcr.state().n_frames"))
    c1 = page.evaluate(colours)
    assert len(c0) == len(c1) > 0 and c0 != c1
    assert "peak" in page.inner_text("#tension-summary")
    assert page.locator("#tension-cursor").is_visible()  # the time cursor over the tensions
    _not_blank(page.locator("#robot-3d").screenshot())
    shots = os.environ.get("HRCR_SHOTS")
    if shots:
        page.screenshot(path=os.path.join(shots, "tension_mode.png"), full_page=True)
    # back to torque mode: no tensions, the plot is hidden
    page.locator("#act-mode input[value=torque]").check()
    page.wait_for_selector("#act-fields", state="hidden")
    old = page.evaluate("window.hrcr.state().run")
    page.click("#run-btn")
    page.wait_for_function("(old) => window.hrcr.state().run !== old", arg=old)
    page.wait_for_selector("#tension-box", state="hidden")
    assert not page.evaluate("window.hrcr.state().tension")
    assert not page.page_errors


def test_kinematics_slider_moves_the_tip(page):
    page.get_by_label("Kinematics").check()
    tip = page.locator("#kin-tip")
    page.wait_for_function("document.querySelector('#kin-tip').innerText.includes('tip')")
    before = tip.inner_text()
    _press_until(page, "#kin-sliders [role=slider]", ["ArrowRight"] * 5,
                 "(b) => document.querySelector('#kin-tip').innerText !== b", arg=before)
    assert tip.inner_text().startswith("tip position: x = ")
    assert "cable 1" in page.inner_text("#kin-cables")
    _not_blank(page.locator("#kin-graph").screenshot())
    # more sections: the sliders follow
    page.fill("#robot-n", "3")
    page.keyboard.press("Enter")
    page.wait_for_function("document.querySelectorAll('#kin-sliders [role=slider]').length == 6")
    page.wait_for_function("document.querySelectorAll('#kin-cables tbody tr').length == 3")
    assert not page.page_errors
