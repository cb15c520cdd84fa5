"""The viewer and the API docs in a real browser: Debian's Chromium driven by selenium against a real server.

External hosts are unresolvable in the browser (``--host-resolver-rules``), as on a closed fleet
network: every page must work from the app's own assets. Without Chromium and its driver the tests
skip on a developer's machine, and fail in CI (``CI=true``), where ``.ci/run`` installs them.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import time
from pathlib import Path

import httpx
import pytest

from service.server_process import ServerProcess
from tests.service.conftest import load

logger = logging.getLogger(__name__)
SCREENSHOT_ENV = "AGV_PLANNER_VIEWER_SCREENSHOT"  # where to keep the viewer's screenshot (docs/viewer.png is one)
WAIT_S = 20.0
JOB_WAIT_S = 180.0


def _chromium() -> tuple[str, str]:
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    missing = [name for name, path in (("chromium", browser), ("chromedriver", driver)) if path is None]
    if missing:
        message = f"{' and '.join(missing)} not installed (Debian: apt-get install chromium chromium-driver)"
        if os.environ.get("CI") == "true":
            pytest.fail(message)
        pytest.skip(message)
    return browser, driver  # type: ignore[return-value]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with ServerProcess(db=tmp_path_factory.mktemp("viewer") / "agv.sqlite3", workers=2) as process:
        with httpx.Client(base_url=process.url, timeout=60) as client:
            assert client.put("/v1/buildings/scenario-1", json=load("scenario-1.json")).status_code == 201
        yield process


@pytest.fixture(scope="module")
def browser():
    binary, driver_path = _chromium()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = binary
    for argument in (
        "--headless=new",
        "--no-sandbox",  # CI runs as root
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--window-size=1400,1100",
        "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",  # no host but loopback resolves: a closed network
    ):
        options.add_argument(argument)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    try:
        driver = webdriver.Chrome(options=options, service=Service(executable_path=driver_path))
    except Exception as error:  # noqa: BLE001  (any start failure is the same verdict)
        if os.environ.get("CI") == "true":
            pytest.fail(f"Chromium did not start: {error}")
        pytest.skip(f"Chromium did not start: {error}")
    driver.set_page_load_timeout(WAIT_S)
    yield driver
    driver.quit()


def wait_for(browser, condition, timeout_s: float = WAIT_S, what: str = "condition"):
    """Poll ``condition(browser)`` until it is truthy; its value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = condition(browser)
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"{what} not met within {timeout_s} s; page says: {browser.find_element('tag name', 'body').text[:500]}")


def open_viewer(browser, url: str) -> None:
    """Load the viewer afresh (a blank page first: a change of the hash alone does not reload it) and wait for its start."""
    browser.get("about:blank")
    browser.get(url)
    wait_for(browser, lambda b: b.execute_script("return document.body.dataset.ready === 'true'"), what="the viewer's start")


def foreign_resources(browser, origin: str) -> list[str]:
    """Every request the page made to anywhere but the app that the browser did not block itself.

    Read from the DevTools network log since the last call: ReDoc asks for its makers' logo, and
    the app's Content-Security-Policy must stop that request in the browser (``blockedReason:
    csp``), before it is sent: on an open network it would leave the machine.
    """
    events = [json.loads(entry["message"])["message"] for entry in browser.get_log("performance")]
    requested = {
        event["params"]["requestId"]: event["params"]["request"]["url"]
        for event in events
        if event["method"] == "Network.requestWillBeSent"
    }
    blocked = {
        event["params"]["requestId"]
        for event in events
        if event["method"] == "Network.loadingFailed" and event["params"].get("blockedReason") == "csp"
    }
    return [url for key, url in requested.items() if not url.startswith((origin, "data:", "blob:")) and key not in blocked]


def test_the_docs_render_with_no_network(browser, server):
    browser.get(f"{server.url}/docs")
    wait_for(browser, lambda b: b.find_elements("css selector", ".swagger-ui .info .title"), what="Swagger UI's title")
    assert "AGV multi-floor planner" in browser.find_element("css selector", ".swagger-ui .info .title").text
    operations = wait_for(browser, lambda b: b.find_elements("css selector", ".opblock"), what="Swagger UI's operations")
    assert len(operations) >= 10
    assert foreign_resources(browser, server.url) == []
    browser.get(f"{server.url}/redoc")
    wait_for(browser, lambda b: b.find_elements("css selector", ".api-content h1"), what="ReDoc's content")
    assert foreign_resources(browser, server.url) == []


def test_the_viewer_selects_exits_runs_a_job_and_plays_it(browser, server, tmp_path):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys

    open_viewer(browser, f"{server.url}/#building=scenario-1")
    ready_ms = browser.execute_script("return performance.getEntriesByName('viewer-ready')[0].startTime")
    paint_ms = wait_for(
        browser,
        lambda b: b.execute_script("return (performance.getEntriesByName('first-contentful-paint')[0] || {}).startTime"),
        what="a paint",
    )
    logger.info("viewer timing: first contentful paint %.0f ms, stored building drawn %.0f ms after navigation", paint_ms, ready_ms)
    assert foreign_resources(browser, server.url) == []

    find = browser.find_element
    assert "scenario-1" in find("id", "building").text
    assert find("id", "problem").get_attribute("hidden")  # nothing failed
    scenario = load("scenario-1.json")
    start_level = scenario["mission"]["start"]["level"]
    obstacles = next(floor for floor in scenario["floors"] if floor["level"] == start_level)["obstacles"]
    assert len(browser.find_elements("css selector", "#floor .obstacle")) == len(obstacles)
    assert find("id", "start-x").get_attribute("value") == str(scenario["mission"]["start"]["x"]).removesuffix(".0")

    # A click on the floor sets the start there; the building's own mission puts it back.
    floor = find("id", "floor")
    ActionChains(browser).move_to_element_with_offset(floor, 40, 20).click().perform()
    clicked_x = float(find("id", "start-x").get_attribute("value"))
    assert clicked_x != scenario["mission"]["start"]["x"]
    find("id", "use-default").click()
    assert float(find("id", "start-x").get_attribute("value")) == scenario["mission"]["start"]["x"]

    find("id", "select-exits").click()
    rows = wait_for(browser, lambda b: b.find_elements("css selector", "#options tbody tr"), what="the exit plans' table")
    with httpx.Client(base_url=server.url, timeout=60) as client:
        expected = client.post("/v1/exit-selections", json={"building_id": "scenario-1"}).json()
    assert len(rows) == len(expected["options"])
    chosen = find("css selector", "#options tr.chosen").text
    assert chosen.startswith(str(expected["chosen"]))
    wait_for(browser, lambda b: b.execute_script("return document.getElementById('pareto').naturalWidth > 0"), what="the Pareto plot")
    assert browser.find_elements("css selector", "#floor .path")  # the chosen leg on the floor shown

    find("id", "submit-job").click()
    wait_for(browser, lambda b: b.execute_script("return document.body.dataset.jobStatus === 'succeeded'"), JOB_WAIT_S, "the job")
    job_rows = browser.find_elements("css selector", "#job-floors tbody tr")
    assert len(job_rows) == len(scenario["connectors"]) + 1 and all("optimal" in row.text for row in job_rows)

    vehicle = find("id", "vehicle")
    at_start = vehicle.get_attribute("points")
    slider = find("id", "time")
    slider.send_keys(Keys.END)  # the slider from the keyboard
    at_end = vehicle.get_attribute("points")
    assert at_end != at_start
    slider.send_keys(Keys.HOME)
    assert vehicle.get_attribute("points") == at_start
    for _ in range(100):
        slider.send_keys(Keys.ARROW_RIGHT)
    assert vehicle.get_attribute("points") not in (at_start, at_end)
    assert "t = " in find("id", "time-value").text

    job_rows[-1].find_element("tag name", "button").click()  # the last floor's trajectory
    assert find("id", "level").get_attribute("value") == str(scenario["mission"]["goal"]["level"])
    find("id", "play").click()
    time.sleep(0.5)
    assert find("id", "vehicle").get_attribute("points") != at_start

    browser.execute_script("window.scrollTo(0, 0)")
    shot = Path(os.environ.get(SCREENSHOT_ENV) or tmp_path / "viewer.png")
    assert browser.save_screenshot(str(shot)) and shot.stat().st_size > 10_000


def test_a_place_sets_a_pose_and_a_link_names_the_building(browser, server):
    from selenium.webdriver.support.ui import Select

    clinic = load("open-rmf/clinic.json")
    with httpx.Client(base_url=server.url, timeout=120) as client:
        assert client.put("/v1/buildings/clinic", json=clinic).status_code in (200, 201)
    open_viewer(browser, f"{server.url}/#building=clinic")
    assert Select(browser.find_element("id", "building")).first_selected_option.get_attribute("value") == "clinic"
    place = clinic["places"][-1]
    Select(browser.find_element("id", "start-place")).select_by_value(place["name"])
    assert float(browser.find_element("id", "start-x").get_attribute("value")) == pytest.approx(place["x"], abs=1e-3)
    assert browser.find_element("id", "start-level").get_attribute("value") == str(place["level"])
    shown = {element.get_attribute("textContent") for element in browser.find_elements("css selector", "#floor .place title")}
    level = int(browser.find_element("id", "level").get_attribute("value"))
    assert shown == {f"place {p['name']}" for p in clinic["places"] if p["level"] == level}
    browser.execute_script("location.hash = 'building=scenario-1'")  # a link followed in place loads that building
    wait_for(browser, lambda b: Select(b.find_element("id", "building")).first_selected_option.get_attribute("value") == "scenario-1")
    wait_for(browser, lambda b: len(b.find_elements("css selector", "#floor .place")) == 0, what="scenario-1's floor (no places)")


def test_a_failed_call_shows_the_problems_detail(browser, server):
    open_viewer(browser, f"{server.url}/#building=scenario-1")
    goal_x = browser.find_element("id", "goal-x")
    goal_x.clear()
    goal_x.send_keys("500")
    browser.find_element("id", "select-exits").click()
    problem = wait_for(
        browser, lambda b: b.find_element("id", "problem").is_displayed() and b.find_element("id", "problem"), what="a problem"
    )
    assert "goal" in problem.text and "500" in problem.text, problem.text
    assert problem.get_attribute("role") == "alert"


def test_an_empty_store_says_how_to_add_a_building(browser, tmp_path):
    with ServerProcess(db=tmp_path / "empty.sqlite3", workers=1) as empty:
        open_viewer(browser, f"{empty.url}/")
        message = browser.find_element("id", "no-buildings")
        assert message.is_displayed() and "PUT /v1/buildings" in message.text
        assert json.loads(browser.execute_script("return JSON.stringify(document.getElementById('problem').hidden)")) is True


def test_on_a_server_with_keys_the_viewer_asks_for_one(browser, tmp_path):
    from selenium.webdriver.common.keys import Keys

    with ServerProcess(db=tmp_path / "keys.sqlite3", workers=1, settings={"api_keys": "viewer-key"}) as keyed:
        with httpx.Client(base_url=keyed.url, timeout=60, headers={"Authorization": "Bearer viewer-key"}) as client:
            assert client.put("/v1/buildings/scenario-1", json=load("scenario-1.json")).status_code == 201
        open_viewer(browser, f"{keyed.url}/")
        problem = browser.find_element("id", "problem")
        assert problem.is_displayed() and "API key" in problem.text
        key = browser.find_element("id", "api-key")
        key.send_keys("viewer-key", Keys.TAB)  # the change event loads the buildings with the key
        wait_for(browser, lambda b: "scenario-1" in b.find_element("id", "building").text, what="the buildings, with the key")
        assert not browser.find_element("id", "problem").is_displayed()
        browser.execute_script("sessionStorage.clear()")
