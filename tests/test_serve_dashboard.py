"""The dashboard in a real headless browser (Debian's chromium through Playwright; nothing is
downloaded), used as a new user would: the page shows the pose as numbers and the plots follow
a move; the move-to form moves the platform; twenty quick jog clicks retarget instead of
queuing; a wave's recorded signals and response are shown; a refusal is one line; after STOP
the poses stay, marked stale, and the page names its own Enable button. Screenshots are kept
under the test's tmp directory."""

from __future__ import annotations

import json
import shutil
import time

import pytest
from playwright import sync_api as playwright_api

from harness.serving import served
from host.serve.retarget import MAX_SPLICE_MARGIN

pytestmark = [pytest.mark.browser, pytest.mark.slow]  # serve --sim and chromium, module-wide

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
#: Seconds beyond a retarget's margin before it takes over: the setpoint lead (0.1 s), a
#: cycle and the braking of a jog at 2 mm/s (well under a millimetre).
SLACK = 0.5
BROWSER_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.fixture(scope="module")
def dashboard(tmp_path_factory):
    directory = tmp_path_factory.mktemp("dashboard")
    with served(directory) as server, playwright_api.sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(directory / "profile"),
            executable_path=CHROMIUM,
            headless=True,
            args=BROWSER_ARGS,
            viewport={"width": 1400, "height": 1000},
        )
        page = context.new_page()
        data = json.loads(server.server_file.read_text())
        page.goto(f"http://127.0.0.1:{data['port']}/#token={data['token']}")
        yield server, page, directory
        context.close()


def cells(page, row: str) -> list[str]:
    return page.locator(f"#{row} td").all_inner_texts()


def test_the_page_loads_and_streams_status(dashboard):
    _, page, _ = dashboard
    page.wait_for_function("window.dashboard.updates > 5", timeout=30_000)
    assert page.locator("#state").inner_text() in ("holding", "moving")
    assert page.locator("#legs tbody tr").count() == 6
    page.wait_for_function("window.dashboard.pictures > 0", timeout=30_000)
    assert page.locator("#camera-0").get_attribute("src").startswith("data:image/jpeg;base64,")
    assert page.locator(".cameras figcaption").all_inner_texts() == ["left camera", "right camera"]
    assert len(cells(page, "pose-desired")) == 6 and cells(page, "pose-measured")[0] != ""


def test_the_plots_and_numbers_follow_a_move(dashboard):
    server, page, directory = dashboard
    server.client.move({"x": 0.02, "theta": 0.03}, velocity=0.04)
    page.wait_for_function(
        "(() => { const h = window.dashboard.history; const last = h[h.length - 1];"
        " return last.measured && last.measured[0] > 0.015; })()",
        timeout=30_000,
    )
    server.client.wait(timeout=30)
    page.wait_for_function("window.dashboard.status.desired[0] > 0.0199", timeout=10_000)  # the stream lags
    desired_x = page.evaluate("window.dashboard.history.map(h => h.desired[0])")
    assert min(desired_x) < 0.001 and max(desired_x) > 0.0199  # the plot's data went from home to the goal
    assert cells(page, "pose-desired")[0] == "20.000" and cells(page, "pose-desired")[5] == "30.000"
    assert abs(float(cells(page, "pose-measured")[0]) - 20.0) < 0.2  # mm, measured by vision
    # the error plotted sets each measurement against the desired pose at its exposure: in a
    # move at 40 mm/s, the camera's latency would read as a millimetre or more
    errors = page.evaluate(
        """(() => {
        const h = window.dashboard.history.filter(e => e.desired && e.measured && e.exposed != null);
        const wanted = desiredAt(h.map(e => e.exposed));
        const worst = pairs => Math.max(...pairs.filter(([m, d]) => d).map(([m, d]) => Math.abs(m[0] - d[0])));
        return [worst(h.map((e, k) => [e.measured, wanted[k]])), worst(h.map(e => [e.measured, e.desired]))];
        })()"""
    )
    assert errors[0] < 0.5 * errors[1], errors  # m: at the exposure, at the status's time
    page.wait_for_timeout(600)  # a redraw and a fresh camera picture
    page.screenshot(path=str(directory / "dashboard.png"), full_page=True)
    assert (directory / "dashboard.png").stat().st_size > 20_000


def test_the_following_error_has_micrometre_steps(dashboard):
    """STATUS's own following error comes in 10 um steps; the page shows the setpoint at the
    sample's time minus the 1 um position."""
    server, page, _ = dashboard
    server.client.move({"x": 0.0, "theta": 0.0}, velocity=0.04)
    page.wait_for_function("window.dashboard.status.state === 'moving'", timeout=10_000)
    seen = set()
    for _ in range(10):
        page.wait_for_timeout(100)
        seen |= {
            float(text) for text in page.locator("#legs tbody td:nth-child(5)").all_inner_texts() if text
        }
    server.client.wait(timeout=30)
    assert any(abs(value) % 10.0 > 0.05 for value in seen), seen


def test_the_move_form_moves_the_platform_there(dashboard):
    server, page, _ = dashboard
    for axis, value in (("x", "3"), ("y", "-4"), ("z", "5"), ("alpha", "0"), ("beta", "0"), ("theta", "-10")):
        page.fill(f"#move-form input[name={axis}]", value)
    page.fill("#move-form input[name=speed]", "20")
    page.click("#move-form button[type=submit]")
    page.wait_for_function(
        "document.getElementById('message').textContent.includes('starts in')", timeout=10_000
    )
    pose = server.client.wait(timeout=30)["desired"]
    assert [pose[axis] for axis in ("x", "y", "z", "theta")] == pytest.approx(
        [0.003, -0.004, 0.005, -0.01], abs=1e-12
    )


def test_twenty_quick_jog_clicks_retarget_instead_of_queuing(dashboard):
    """Each click while moving retargets one step beyond where the platform can stop, so it
    comes to rest a step past where the jog's speed took it by the last retarget (twenty
    queued moves of 5 mm climbed 100 mm)."""
    server, page, _ = dashboard
    step, speed = 0.005, 0.002  # m, m/s: the platform moves little while clicked
    start = server.client.wait(timeout=30)["desired"]["z"]
    page.select_option("#jog-axis", "z")
    page.select_option("#jog-step", str(step))
    page.select_option("#jog-speed", str(speed))
    clicked = time.monotonic()
    for _ in range(20):
        page.click("#jog-plus")
    last_click, at_last_click = time.monotonic(), server.client.status()["desired"]["z"]
    page.wait_for_function("!window.dashboard.jogging.busy", timeout=60_000)
    answered = time.monotonic()
    end = server.client.wait(timeout=60)["desired"]["z"]
    # the last retarget takes over at most a lead, its margin and a cycle after its answer
    # (SLACK s), and goes a step beyond where the platform could stop then
    assert end - at_last_click <= step + speed * (answered - last_click + MAX_SPLICE_MARGIN + SLACK)
    assert end - start <= step + speed * (answered - clicked + MAX_SPLICE_MARGIN + SLACK)
    assert end > at_last_click  # the clicks did move it up


def test_a_wave_shows_its_recorded_signals_and_response(dashboard):
    _, page, directory = dashboard
    page.select_option("#wave-form select[name=axis]", "x")
    page.fill("#wave-form input[name=amplitude]", "1")
    page.fill("#wave-form input[name=frequency]", "1")
    page.fill("#wave-form input[name=cycles]", "2")
    page.click("#wave-form button[type=submit]")
    page.wait_for_function("window.dashboard.recording !== null", timeout=120_000)
    response = page.evaluate("window.dashboard.response")
    recording = page.evaluate(
        "({rows: window.dashboard.recording.rows, lost: window.dashboard.recording.lost})"
    )
    assert recording["rows"] > 500 and recording["lost"] == 0
    assert 0.8 < response["amplitude_ratio"] < 1.2 and "true_amplitude_ratio" in response
    text = page.locator("#response-measured").inner_text()
    assert text.startswith("measured: ") and "phase lag" in text and "RMS error" in text
    page.screenshot(path=str(directory / "wave.png"), full_page=True)


def test_a_refusal_is_one_line(dashboard):
    _, page, _ = dashboard
    page.fill("#move-form input[name=z]", "500")
    page.click("#move-form button[type=submit]")
    page.wait_for_function(
        "document.getElementById('message').textContent.includes('out of reach')", timeout=10_000
    )
    message = page.locator("#message")
    assert "more)" in message.inner_text() and "; " not in message.inner_text()
    assert "leg 6" in message.get_attribute("title")  # every limit in the tooltip
    assert message.evaluate("e => e.getBoundingClientRect().height") < 30  # px: one line
    page.fill("#move-form input[name=z]", "5")


def test_after_stop_the_poses_stay_marked_stale_and_enable_is_named(dashboard):
    server, page, directory = dashboard
    server.client.move({"z": 0.0}, velocity=0.01)  # a slow move, stopped half way
    page.wait_for_function("window.dashboard.status.state === 'moving'", timeout=10_000)
    page.click("#stop")
    page.wait_for_function("window.dashboard.status.state === 'stopped'", timeout=20_000)
    status = server.client.status()
    assert status["state"] == "stopped" and all(
        leg["state"] in ("DISABLED", "STOPPING") for leg in status["legs"]
    )
    assert status["desired"] is None and status["at_stop"]["desired"]["z"] > 0.0
    assert "stale" in page.locator("#pose").get_attribute("class")
    assert float(cells(page, "pose-desired")[2]) == pytest.approx(
        status["at_stop"]["desired"]["z"] * 1e3, abs=1e-3
    )
    assert "at the stop" in page.locator("#pose-note").inner_text()
    page.click("#jog-plus")  # refused: nothing moves before Enable
    page.wait_for_function(
        "document.getElementById('message').textContent.includes('Enable')", timeout=10_000
    )
    assert "stewart-host" not in page.locator("#message").inner_text()
    page.screenshot(path=str(directory / "stopped.png"), full_page=True)
    page.click("#enable")
    page.wait_for_function("window.dashboard.status.state === 'holding'", timeout=20_000)
    # held again: the numbers are live once the first held pose comes (a cycle or two later)
    page.wait_for_function("!document.getElementById('pose').classList.contains('stale')", timeout=5_000)
    assert page.locator("#pose-note").inner_text() == "home frame; mm and mrad"
