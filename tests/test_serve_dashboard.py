"""The dashboard in a real headless browser (Debian's chromium through Playwright; nothing is
downloaded): the page loads, the plots follow the simulated rig as it moves, the camera
pictures arrive, a jog moves the platform and STOP stops it. A screenshot is kept under
the test's tmp directory."""

from __future__ import annotations

import json
import shutil

import pytest

from harness.serving import served

pytestmark = pytest.mark.browser

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
playwright_api = pytest.importorskip(
    "playwright.sync_api", reason="playwright is not installed (pip install -e '.[test]')"
)
if not shutil.which("chromium"):
    pytest.skip("no chromium (apt-get install -y chromium)", allow_module_level=True)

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


@pytest.mark.slow
def test_the_page_loads_and_streams_status(dashboard):
    _, page, _ = dashboard
    page.wait_for_function("window.dashboard.updates > 5", timeout=30_000)
    assert page.locator("#state").inner_text() in ("holding", "moving")
    assert page.locator("#legs tbody tr").count() == 6
    page.wait_for_function("window.dashboard.pictures > 0", timeout=30_000)
    assert page.locator("#camera-0").get_attribute("src").startswith("data:image/jpeg;base64,")


@pytest.mark.slow
def test_the_plots_follow_a_move(dashboard):
    server, page, directory = dashboard
    server.client.move({"x": 0.02, "theta": 0.03}, velocity=0.04)
    page.wait_for_function(
        "(() => { const h = window.dashboard.history; const last = h[h.length - 1];"
        " return last.measured && last.measured[0] > 0.015; })()",
        timeout=30_000,
    )
    server.client.wait(timeout=30)
    page.wait_for_function(
        "window.dashboard.status.desired[0] > 0.0199", timeout=10_000
    )  # the stream lags a little
    desired_x = page.evaluate("window.dashboard.history.map(h => h.desired[0])")
    assert min(desired_x) < 0.001 and max(desired_x) > 0.0199  # the plot's data went from home to the goal
    page.wait_for_timeout(600)  # a redraw and a fresh camera picture
    page.screenshot(path=str(directory / "dashboard.png"), full_page=True)
    assert (directory / "dashboard.png").stat().st_size > 20_000


@pytest.mark.slow
def test_jog_moves_and_stop_stops(dashboard):
    server, page, _ = dashboard
    status = server.client.status()
    before, sequence = status["desired"]["z"], status["sequence"]
    page.select_option("#jog-axis", "z")
    page.click("#jog-plus")
    page.wait_for_function(f"window.dashboard.status.sequence > {sequence}", timeout=10_000)
    server.client.wait(timeout=30)
    assert server.client.pose()["desired"]["z"] == pytest.approx(before + 0.005, abs=1e-9)
    server.client.move({"z": 0.0}, velocity=0.01)  # a slow move, stopped half way
    page.wait_for_function("window.dashboard.status.state === 'moving'", timeout=10_000)
    page.click("#stop")
    page.wait_for_function("window.dashboard.status.state === 'stopped'", timeout=20_000)
    status = server.client.status()
    assert status["state"] == "stopped" and all(
        leg["state"] in ("DISABLED", "STOPPING") for leg in status["legs"]
    )
    page.click("#jog-plus")  # refused: nothing moves before Enable
    page.wait_for_function(
        "document.getElementById('message').textContent.includes('enable')", timeout=10_000
    )
    page.click("#enable")
    page.wait_for_function("window.dashboard.status.state === 'holding'", timeout=20_000)
