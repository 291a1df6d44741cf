"""The route viewer in a real headless Chromium (selenium) against a real ``gnpn serve``.

Needs the Debian packages chromium and chromium-driver (``make browser`` installs them as
root); the driver path is given explicitly, so selenium never downloads anything.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest

from .helpers import REPO, running_server

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
#: The docs' screenshots (this one in docs/api.md; quickstart.png beside it, the README's); a
#: test run refreshes them only when asked (GNPN_UPDATE_SCREENSHOT=1),
#: so running the suite never changes a committed file.
README_SCREENSHOT = REPO / "docs" / "images" / "viewer.png"
SHIPPED_MODEL = REPO / "model_store" / "gnpn"

if not (os.access(CHROMIUM, os.X_OK) and os.access(CHROMEDRIVER, os.X_OK)):
    pytest.skip(
        "chromium/chromedriver not installed: run make browser as root", allow_module_level=True
    )
webdriver = pytest.importorskip(
    "selenium.webdriver", reason="selenium not installed: pip install -e '.[dev]'"
)
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402

CHROMIUM_FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-dev-shm-usage",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)


@pytest.fixture(scope="module")
def viewer_server(tmp_path_factory):
    """``gnpn serve`` with the shipped checkpoint (what an operator sees), on a free port."""
    with running_server(
        SHIPPED_MODEL, tmp_path_factory.mktemp("viewer-logs"), solve_concurrency=2
    ) as process:
        yield process


@pytest.fixture(scope="module")
def browser() -> Iterator:
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    with tempfile.TemporaryDirectory(prefix="gnpn-chromium-") as profile:
        options.add_argument(f"--user-data-dir={profile}")
        options.add_argument("--window-size=1440,1600")
        driver = webdriver.Chrome(
            service=Service(executable_path=str(CHROMEDRIVER)), options=options
        )
        try:
            yield driver
        finally:
            driver.quit()


#: Waits for the page that only catch a hang: a loaded machine is slower and must still pass.
HANG_S = 300.0


def _wait_state(driver, *states: str, timeout: float = HANG_S) -> str:
    def state(d):
        value = d.find_element(By.TAG_NAME, "body").get_attribute("data-state")
        return value if value in states else None

    return WebDriverWait(driver, timeout, poll_frequency=0.05).until(state)


def _open(driver, url: str) -> None:
    driver.get(url + "/")
    assert _wait_state(driver, "ready", "error") == "ready", driver.find_element(
        By.ID, "error"
    ).text


def _set_request(driver, text: str) -> None:
    driver.execute_script(
        "var t = document.getElementById('request'); t.value = arguments[0];"
        "t.dispatchEvent(new Event('input'));",
        text,
    )


def _run(driver, timeout: float = HANG_S) -> str:
    driver.find_element(By.ID, "run").click()
    _wait_state(driver, "running", "done", "error")
    return _wait_state(driver, "done", "error", timeout=timeout)


def _hover_task(driver, index: int) -> str:
    """Move the pointer over point ``index`` of the drawing (a task, or a shipment stop after
    the tasks); the tooltip's text."""
    return str(
        driver.execute_script(
            "var p = window.gnpnViewer.view.taskXY[arguments[0]];"
            "var s = document.getElementById('drawing'), m = s.getScreenCTM();"
            "var q = new DOMPoint(p[0], p[1]).matrixTransform(m);"
            "s.dispatchEvent(new PointerEvent('pointermove', {clientX: q.x, clientY: q.y, "
            "bubbles: true}));"
            "return new Promise(function (done) { requestAnimationFrame(function () {"
            "done(document.getElementById('tooltip').textContent); }); });",
            index,
        )
    )


def _api_answer(url: str, text: str) -> dict:
    response = httpx.post(
        url + "/allocate",
        content=text,
        headers={"content-type": "application/json"},
        timeout=HANG_S,
    )
    assert response.status_code == 200, response.text
    return response.json()


def _check_makespan(driver, makespan: float) -> None:
    """#makespan reads the makespan to 4 significant digits; its data-value is the API's float."""
    element = driver.find_element(By.ID, "makespan")
    assert float(element.get_attribute("data-value")) == makespan
    shown = float(element.text)
    assert abs(shown - makespan) <= 0.5 * 10 ** (math.floor(math.log10(makespan)) - 3)
    assert len(element.text.replace(".", "").lstrip("0")) <= max(4, len(str(int(makespan))))


def test_first_example_runs_and_matches_the_api(viewer_server, browser):
    """The page opens with the first bundled example; Run draws one route element per robot
    (longest marked), #makespan is the API's own makespan for the same body (rounded; exactly in
    data-value), the table has a row per robot, hovering a task names it; takes a screenshot
    (docs/images/viewer.png with GNPN_UPDATE_SCREENSHOT=1)."""
    _open(browser, viewer_server.url)
    first = (REPO / "examples" / "mixed_fleet.json").read_text(encoding="utf-8")
    text = browser.find_element(By.ID, "request").get_attribute("value")
    assert text == first
    assert _run(browser) == "done", browser.find_element(By.ID, "error").text
    assert browser.execute_script("return window.gnpnViewer.lastSentBody") == text
    request, answer = json.loads(text), _api_answer(viewer_server.url, text)

    routes = browser.find_elements(By.CSS_SELECTOR, "#drawing [data-robot-id]")
    assert sorted(r.get_attribute("data-robot-id") for r in routes) == sorted(
        robot["id"] for robot in request["robots"]
    )
    _check_makespan(browser, answer["summary"]["makespan"])
    longest = max(answer["routes"], key=lambda r: r["length"])["robot_id"]
    (marked,) = browser.find_elements(By.CSS_SELECTOR, '#drawing [data-longest="true"]')
    assert marked.get_attribute("data-robot-id") == longest
    rows = browser.find_elements(By.CSS_SELECTOR, "#routes-body tr")
    assert len(rows) == len(request["robots"])
    assert browser.find_element(By.CSS_SELECTOR, "#routes-body tr.longest").text.find(longest) >= 0

    # Hover the first task of the longest route: the tooltip names it (one listener, grid lookup).
    task_id = next(r for r in answer["routes"] if r["robot_id"] == longest)["task_ids"][0]
    index = [t["id"] for t in request["tasks"]].index(task_id)
    tip = _hover_task(browser, index)
    assert task_id in tip and f"robot {longest} · stop 1 of" in tip
    arrival = next(r for r in answer["routes"] if r["robot_id"] == longest)["arrival_times"][0]
    assert f"arrival time {arrival:.3f} (from the answer)" in tip  # answers carry arrival_times

    screenshot = (
        README_SCREENSHOT
        if os.environ.get("GNPN_UPDATE_SCREENSHOT") == "1"
        else Path(tempfile.mkdtemp()) / "viewer.png"
    )
    screenshot.parent.mkdir(parents=True, exist_ok=True)
    browser.execute_script("window.scrollTo(0, 0)")
    browser.save_screenshot(str(screenshot))
    assert screenshot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert screenshot.stat().st_size > 50_000


def test_routes_table_sorts_by_length(viewer_server, browser):
    """Clicking the Length header orders the rows by length, longest first, then reverses."""
    _open(browser, viewer_server.url)
    assert _run(browser) == "done"
    header = browser.find_element(By.CSS_SELECTOR, 'th button[data-sort="length"]')

    def lengths() -> list[float]:
        cells = browser.find_elements(By.CSS_SELECTOR, "#routes-body tr td:nth-child(4)")
        return [float(c.text) for c in cells]

    header.click()
    assert lengths() == sorted(lengths(), reverse=True) and len(set(lengths())) > 1
    header.click()
    assert lengths() == sorted(lengths())


def test_invalid_request_shows_the_pointer(viewer_server, browser):
    """A task location with one coordinate: the API's 422 is shown in #error with the pointer
    /tasks/0/location, and the offending value is selected in the textarea."""
    _open(browser, viewer_server.url)
    request = json.loads(browser.find_element(By.ID, "request").get_attribute("value"))
    request["tasks"][0]["location"] = [0.5]
    _set_request(browser, json.dumps(request, indent=2))
    assert _run(browser) == "error"
    error = browser.find_element(By.ID, "error")
    assert error.is_displayed()
    assert "/tasks/0/location" in error.text and "422" in error.text
    pointers = [b.text for b in error.find_elements(By.CSS_SELECTOR, "button.pointer")]
    assert pointers == ["/tasks/0/location"]
    selected = browser.execute_script(
        "var t = document.getElementById('request');"
        "return t.value.slice(t.selectionStart, t.selectionEnd);"
    )
    assert json.loads(selected) == [0.5]
    assert browser.find_elements(By.CSS_SELECTOR, "#drawing [data-robot-id]") == []


def test_controls_override_the_body_only_once_changed(viewer_server, browser):
    """Untouched, the textarea's text is sent verbatim; after changing makespan_weight and
    time_limit_ms, the same JSON with those two values is sent and the answer matches the API."""
    _open(browser, viewer_server.url)
    text = browser.find_element(By.ID, "request").get_attribute("value")
    for control, value in (("weight", "0.5"), ("time-limit", "150")):
        field = browser.find_element(By.ID, control)
        field.clear()
        field.send_keys(value)
    assert _run(browser) == "done"
    sent = json.loads(browser.execute_script("return window.gnpnViewer.lastSentBody"))
    expected = json.loads(text)
    expected["objective"]["makespan_weight"] = 0.5
    expected["options"]["time_limit_ms"] = 150
    assert sent == expected
    assert browser.find_element(By.ID, "request").get_attribute("value") == text


def test_svg_and_png_exports(viewer_server, browser):
    """The SVG export is a stand-alone document with every route path; the PNG export is a real
    PNG of twice the drawing's size."""
    _open(browser, viewer_server.url)
    assert _run(browser) == "done"
    svg = browser.execute_script("return window.gnpnViewer.exportSvg()")
    assert svg.startswith('<svg xmlns="http://www.w3.org/2000/svg"')
    assert svg.count("data-robot-id=") == 5 and "makespan" in svg
    png = browser.execute_async_script(
        "var done = arguments[arguments.length - 1];"
        "window.gnpnViewer.exportPng().then(function (b) { return b.arrayBuffer(); })"
        ".then(function (buf) { var a = new Uint8Array(buf);"
        "done({size: a.length, head: Array.from(a.slice(0, 8)),"
        "width: new DataView(buf).getUint32(16), height: new DataView(buf).getUint32(20)}); })"
        ".catch(function (e) { done({error: String(e)}); });"
    )
    assert png.get("error") is None, png
    assert bytes(png["head"]) == b"\x89PNG\r\n\x1a\n" and png["size"] > 20_000
    assert png["width"] == 2000  # the 1000-unit view at scale 2


def _large_request(num_tasks=5000, num_robots=500, depots=25, seed=5) -> dict:
    rng = np.random.default_rng(seed)
    places = (rng.random((depots, 2)) * 1000).round(2)
    tasks = (rng.random((num_tasks, 2)) * 1000).round(2)
    return {
        "robots": [
            {"id": f"amr-{j:03d}", "depot": places[j % depots].tolist()} for j in range(num_robots)
        ],
        "tasks": [{"id": f"task-{i:04d}", "location": p.tolist()} for i, p in enumerate(tasks)],
        "options": {"time_limit_ms": 0, "seed": 0},
    }


def test_a_5000_task_500_robot_answer_draws_in_one_pass(viewer_server, browser):
    """At the API's caps (5,000 tasks, 500 robots): 500 route paths, all tasks in one path (plus
    its outline), no per-task elements (so it draws in one pass; how fast is the machine's
    business, not this test's)."""
    _open(browser, viewer_server.url)
    text = json.dumps(_large_request())
    _set_request(browser, text)
    assert _run(browser) == "done", browser.find_element(By.ID, "error").text
    routes = browser.find_elements(By.CSS_SELECTOR, "#drawing [data-robot-id]")
    assert len(routes) == 500
    elements = browser.execute_script("return document.querySelectorAll('#drawing *').length")
    assert elements < 3 * 500 + 200  # route + arrows per robot, a few shared paths and labels
    assert len(browser.find_elements(By.CSS_SELECTOR, "#drawing .tasks path")) == 2
    # measured and printed, never asserted: how long a draw takes is the machine's business
    draw_ms = browser.execute_script("return window.gnpnViewer.lastDrawMs")
    print(f"5000 tasks / 500 robots: drawn in {draw_ms:.1f} ms")
    assert len(browser.find_elements(By.CSS_SELECTOR, "#routes-body tr")) == 500


def test_upload_replaces_the_request(viewer_server, browser):
    """Choosing a file in the upload field puts its text, unchanged, in the textarea."""
    _open(browser, viewer_server.url)
    path = REPO / "examples" / "single_depot.json"
    browser.find_element(By.ID, "upload").send_keys(str(path))
    WebDriverWait(browser, HANG_S).until(
        lambda d: (
            d.find_element(By.ID, "request").get_attribute("value")
            == path.read_text(encoding="utf-8")
        )
    )
    assert browser.find_element(By.ID, "request-info").text.startswith("4 robots, 20 tasks")


def test_behind_an_api_key_the_page_loads_and_sends_the_key(model_dir, browser, tmp_path):
    """With GNPN_API_KEY set: the page and the example load without a key; Run without it
    shows the 401 in #error; with the key typed in the field the run succeeds."""
    with running_server(model_dir, tmp_path, api_key="viewer-key") as server:
        _open(browser, server.url)
        assert _run(browser) == "error"
        assert "401" in browser.find_element(By.ID, "error").text
        browser.find_element(By.ID, "api-key").send_keys("viewer-key")
        assert _run(browser) == "done", browser.find_element(By.ID, "error").text
        assert browser.find_element(By.ID, "error").is_displayed() is False
        assert len(browser.find_elements(By.CSS_SELECTOR, "#drawing [data-robot-id]")) == 5


def test_future_fields_and_hostile_ids_are_drawn_as_text(viewer_server, browser):
    """An answer with start/end robots, arrival_times, durations and an unassigned list: starts
    and ends are drawn, the duration column appears, the tooltip gives the arrival time, the
    unassigned table lists code and detail; an id full of HTML stays text (no element made)."""
    _open(browser, viewer_server.url)
    hostile = '<img src=x onerror="window.pwned=1">'
    request = {
        "robots": [
            {"id": hostile, "depot": [0, 0], "start": [1, 9], "end": [9, 1]},
            {"id": "r2", "depot": [10, 10]},
        ],
        "tasks": [
            {"id": "a", "location": [2, 5]},
            {"id": "b", "location": [5, 5]},
            {"id": "c", "location": [8, 8]},
            {"id": "d", "location": [4, 1]},
        ],
    }
    answer = {
        "routes": [
            {
                "robot_id": hostile,
                "task_ids": ["a", "b"],
                "length": 14.0,
                "arrival_times": [4.5, 7.25],
                "duration": 20.5,
            },
            {"robot_id": "r2", "task_ids": ["c"], "length": 5.66, "duration": 6.0},
        ],
        "summary": {
            "makespan": 14.0,
            "total_length": 19.66,
            "mean_length": 9.83,
            "objective": 13.583,
        },
        "unassigned": [{"task_id": "d", "code": "unreachable", "detail": "no robot can reach d"}],
    }
    browser.execute_script("window.gnpnViewer.show(arguments[0], arguments[1]);", request, answer)
    tip = _hover_task(browser, 1)
    assert "arrival time 7.250 (from the answer)" in tip and "stop 2 of 2" in tip
    assert browser.find_element(By.ID, "makespan").text == "14"
    for marker in ("starts", "ends", "unassigned", "depots"):
        assert browser.find_elements(By.CSS_SELECTOR, f"#drawing path.{marker}"), marker
    assert browser.find_element(By.CSS_SELECTOR, "th.duration-col").is_displayed()
    cells = [c.text for c in browser.find_elements(By.CSS_SELECTOR, "#routes-body td")]
    assert hostile in cells and "20.5000" in cells
    unassigned = browser.find_element(By.ID, "unassigned-body").text
    assert "unreachable" in unassigned and "no robot can reach d" in unassigned
    route = browser.find_elements(By.CSS_SELECTOR, "#drawing [data-robot-id]")[0]
    assert route.get_attribute("data-robot-id") in (hostile, "r2")
    assert browser.find_elements(By.CSS_SELECTOR, "img") == []
    assert browser.execute_script("return window.pwned === undefined")


def test_results_are_read_to_a_few_significant_digits(viewer_server, browser):
    """The makespan, the summary and the computing times show a few significant digits and no
    exponent (a sub-microsecond search in µs); data-value keeps the makespan's every digit."""
    _open(browser, viewer_server.url)
    request = {
        "robots": [{"id": "r1", "depot": [0, 0]}],
        "tasks": [{"id": "a", "location": [1, 2]}],
    }
    answer = {
        "routes": [{"robot_id": "r1", "task_ids": ["a"], "length": 2.426970035835291}],
        "summary": {
            "makespan": 2.426970035835291,
            "total_length": 1234.56789,
            "mean_length": 0.000123456,
            "objective": 2.426970035835291,
        },
        "unassigned": [],
        "computing_times": {
            "inference_ms": 12.3456,
            "routing_ms": 0.0421,
            "search_ms": 0.000832,
            "total_ms": 0.0,
        },
    }
    browser.execute_script("window.gnpnViewer.show(arguments[0], arguments[1]);", request, answer)
    makespan = browser.find_element(By.ID, "makespan")
    assert makespan.text == "2.427"
    assert makespan.get_attribute("data-value") == "2.426970035835291"
    summary = browser.find_element(By.ID, "summary-rest").text
    assert "1235" in summary and "0.0001235" in summary and "2.427" in summary
    times = browser.find_element(By.ID, "times").text
    for shown in ("inference 12.3 ms", "routing 0.0421 ms", "search 0.832 \u00b5s", "total 0 ms"):
        assert shown in times, times
    assert "e-" not in times and "e-" not in summary


def test_a_matrix_only_request_fills_the_table_and_says_why_nothing_is_drawn(
    viewer_server, browser
):
    """Travel-cost matrices without coordinates: the note explains the empty map, the routes
    table has one row per robot and #makespan is the API's."""
    _open(browser, viewer_server.url)
    example = json.loads((REPO / "examples" / "warehouse_one_way.json").read_text())
    for robot in example["robots"]:
        del robot["depot"]
    for task in example["tasks"]:
        del task["location"]
    text = json.dumps(example)
    _set_request(browser, text)
    assert _run(browser) == "done"
    answer = _api_answer(viewer_server.url, text)
    _check_makespan(browser, answer["summary"]["makespan"])
    rows = browser.find_elements(By.CSS_SELECTOR, "#routes-body tr")
    assert len(rows) == len(example["robots"])
    note = browser.find_element(By.ID, "empty-note")
    assert note.is_displayed() and "only travel-cost matrices" in note.text


def test_running_right_after_an_edit_keeps_the_answer(viewer_server, browser):
    """An edit then an immediate run: the pending preview of the edit does not draw over the
    answer (the routes stay drawn and #makespan stays set)."""
    _open(browser, viewer_server.url)
    text = browser.find_element(By.ID, "request").get_attribute("value")
    browser.execute_script(
        "var t = document.getElementById('request'); t.value = arguments[0];"
        "t.dispatchEvent(new Event('input')); document.getElementById('run').click();",
        text,
    )
    assert _wait_state(browser, "done", "error") == "done"
    # Past the preview's 250 ms debounce by the page's own clock: a timer set now fires after
    # the preview's (set at the edit), however slowly the loaded browser runs its timers.
    browser.set_script_timeout(HANG_S)
    browser.execute_async_script("setTimeout(arguments[arguments.length - 1], 600);")
    robots = json.loads(text)["robots"]
    assert len(browser.find_elements(By.CSS_SELECTOR, "#drawing [data-robot-id]")) == len(robots)
    assert browser.find_element(By.ID, "makespan").text not in ("", "—")


def test_the_warehouse_fleet_runs_with_its_open_tour_and_unassigned_tasks(viewer_server, browser):
    """examples/warehouse_fleet.json run through the page: the unassigned table lists the three
    left-out tasks with their codes, the longest-duration route is the one marked, and the open
    tour's path ends at its last task (no way back drawn)."""
    _open(browser, viewer_server.url)
    text = (REPO / "examples" / "warehouse_fleet.json").read_text(encoding="utf-8")
    _set_request(browser, text)
    assert _run(browser) == "done", browser.find_element(By.ID, "error").text
    answer = _api_answer(viewer_server.url, text)
    unassigned = browser.find_element(By.ID, "unassigned-body").text
    for entry in answer["unassigned"]:
        assert entry["task_id"] in unassigned and entry["code"] in unassigned
    longest = max(answer["routes"], key=lambda r: r["duration"])["robot_id"]
    (marked,) = browser.find_elements(By.CSS_SELECTOR, '#drawing [data-longest="true"]')
    assert marked.get_attribute("data-robot-id") == longest
    tugger = next(r for r in answer["routes"] if r["robot_id"] == "tugger")
    last = [t["id"] for t in json.loads(text)["tasks"]].index(tugger["task_ids"][-1])
    end = browser.execute_script(
        "var v = window.gnpnViewer.view, k = v.routes.findIndex(function (r) {"
        "return r.robotId === 'tugger'; }); var p = v.routes[k].points;"
        "return [p.length, p[p.length - 1], v.taskXY[arguments[0]]];",
        last,
    )
    assert end[0] == len(tugger["task_ids"]) + 1  # start, then one point per task
    assert end[1] == pytest.approx(end[2])


def test_the_readme_example_is_the_plan_of_the_readme_picture(viewer_server, browser):
    """Choosing the bundled single-depot example (the README's curl body) and running it draws
    one route per robot, the API's makespan for that body; writes docs/images/quickstart.png,
    the README's picture of that plan, with GNPN_UPDATE_SCREENSHOT=1."""
    from selenium.webdriver.support.ui import Select

    _open(browser, viewer_server.url)
    Select(browser.find_element(By.ID, "example")).select_by_value("single_depot")
    text = (REPO / "examples" / "single_depot.json").read_text(encoding="utf-8")
    WebDriverWait(browser, HANG_S).until(
        lambda d: d.find_element(By.ID, "request").get_attribute("value") == text
    )
    assert _wait_state(browser, "ready") == "ready"
    assert _run(browser) == "done", browser.find_element(By.ID, "error").text
    answer = _api_answer(viewer_server.url, text)
    routes = browser.find_elements(By.CSS_SELECTOR, "#drawing [data-robot-id]")
    assert sorted(r.get_attribute("data-robot-id") for r in routes) == sorted(
        route["robot_id"] for route in answer["routes"]
    )
    makespan = float(browser.find_element(By.ID, "makespan").text)
    assert makespan == pytest.approx(answer["summary"]["makespan"], rel=1e-3)

    screenshot = (
        README_SCREENSHOT.with_name("quickstart.png")
        if os.environ.get("GNPN_UPDATE_SCREENSHOT") == "1"
        else Path(tempfile.mkdtemp()) / "quickstart.png"
    )
    browser.execute_script("window.scrollTo(0, 0)")
    browser.save_screenshot(str(screenshot))
    assert screenshot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_time_limit_above_the_synchronous_cap_runs_as_a_job(viewer_server, browser):
    """time_limit_ms above /allocate's cap: the page submits a job, shows the best makespan
    while it runs (never rising), the Run button stops it, and the drawn answer is the job's
    result (the best plan so far, status cancelled)."""
    _open(browser, viewer_server.url)
    rng = np.random.default_rng(4)
    request = {
        "robots": [{"id": f"r{j}", "depot": [50.0, 50.0]} for j in range(5)],
        "tasks": [{"id": f"t{i}", "location": (rng.random(2) * 100).tolist()} for i in range(150)],
        # Makespan alone is the objective: the best plan's makespan then never rises, however
        # far the search got before the Stop click (at 0.9 a better plan may be a longer one).
        "objective": {"makespan_weight": 1.0},
        # The job cap: a limit the loaded machine never reaches before the Stop click.
        "options": {"time_limit_ms": 600_000, "seed": 0},
    }
    _set_request(browser, json.dumps(request))
    browser.find_element(By.ID, "run").click()
    WebDriverWait(browser, HANG_S, poll_frequency=0.1).until(
        lambda d: len(d.execute_script("return window.gnpnViewer.jobProgress || []")) >= 4
    )
    assert browser.find_element(By.ID, "run").text == "Stop job"
    assert "best makespan" in browser.find_element(By.ID, "status").text
    browser.find_element(By.ID, "run").click()
    assert _wait_state(browser, "done", "error") == "done"
    seen = browser.execute_script("return window.gnpnViewer.jobProgress")
    # never rising; the result's makespan (the last poll) is recomputed from its routes, so it
    # may differ from the search's running sum in the last bits
    assert all(later <= earlier * (1 + 1e-12) for earlier, later in zip(seen, seen[1:])), seen
    job_id = browser.execute_script("return window.gnpnViewer.jobId")
    job = httpx.get(f"{viewer_server.url}/jobs/{job_id}", timeout=30).json()
    assert job["status"] == "cancelled"
    _check_makespan(browser, job["result"]["summary"]["makespan"])  # rounded as it reads
    assert browser.find_element(By.ID, "run").text == "Run allocation"


def test_a_shipment_is_drawn_as_a_linked_pair_with_the_load_on_hover(viewer_server, browser):
    """examples/shipments.json run through the page: one dashed link per served shipment from
    its pickup (triangle) to its delivery (square), the legend's shipment items shown, and
    hovering a stop tells which shipment it is, its amount and the load after it, as the
    API's steps give it (capacity included); a shipment left out is marked at both stops."""
    _open(browser, viewer_server.url)
    text = (REPO / "examples" / "shipments.json").read_text(encoding="utf-8")
    request = json.loads(text)
    _set_request(browser, text)
    assert _run(browser) == "done", browser.find_element(By.ID, "error").text
    answer = _api_answer(viewer_server.url, text)
    links = browser.find_elements(By.CSS_SELECTOR, "#drawing path.shipment-link")
    assert sorted(link.get_attribute("data-shipment-id") for link in links) == sorted(
        s["id"] for s in request["shipments"]
    )
    for marker in ("pickups", "deliveries"):
        assert browser.find_elements(By.CSS_SELECTOR, f"#drawing path.{marker}"), marker
    legend = browser.find_elements(By.CSS_SELECTOR, "#legend .legend-shipment")
    assert legend and all(item.is_displayed() for item in legend)
    capacity = {r["id"]: r["capacity"] for r in request["robots"]}
    num_tasks = len(request["tasks"])
    stops = {
        (kind, s["id"]): num_tasks + 2 * k + offset
        for k, s in enumerate(request["shipments"])
        for offset, kind in enumerate(("pickup", "delivery"))
    }
    hovered = 0
    for route in answer["routes"]:
        for step in route["steps"]:
            if step["type"] == "task":
                continue
            tip = _hover_task(browser, stops[(step["type"], step["id"])])
            assert f"{step['type']} of shipment {step['id']}" in tip, tip
            load = "[" + ", ".join(str(v) for v in step["load"]) + "]"
            limit = "[" + ", ".join(str(v) for v in capacity[route["robot_id"]]) + "]"
            assert f"load after the stop {load} of capacity {limit}" in tip, tip
            hovered += 1
    assert hovered >= 2
    left = [u for u in answer["unassigned"] if u["kind"] == "shipment"]
    if left:
        tip = _hover_task(browser, stops[("delivery", left[0]["task_id"])])
        assert f"unassigned: {left[0]['code']}" in tip, tip


def test_stops_of_a_shown_answer_follow_its_steps(viewer_server, browser):
    """An answer shown as /allocate would return it: the route's points follow its steps
    (start, pickup, task, delivery, back), the link joins the shipment's two stops, the hover
    on the task gives its stop number among all stops and its load, and the schedule strip
    has a block per stop and a window bar per windowed stop, a shipment's drop included."""
    _open(browser, viewer_server.url)
    request = {
        "robots": [{"id": "r", "depot": [0, 0], "capacity": [2]}],
        "tasks": [{"id": "a", "location": [5, 5], "time_windows": [[0, 30]]}],
        "shipments": [
            {
                "id": "s",
                "amount": [2],
                "pickup": {"location": [2, 8]},
                "delivery": {"location": [8, 2], "time_windows": [[10, 20]]},
            }
        ],
    }
    steps = [
        {"type": "pickup", "id": "s", "arrival": 8.25, "service_start": 8.25, "load": [2]},
        {"type": "task", "id": "a", "arrival": 12.5, "service_start": 12.5, "load": [2]},
        {"type": "delivery", "id": "s", "arrival": 16.7, "service_start": 16.7, "load": [0]},
    ]
    answer = {
        "routes": [
            {
                "robot_id": "r",
                "task_ids": ["a"],
                "length": 25.0,
                "duration": 25.0,
                "arrival_times": [12.5],
                "start_load": [0],
                "steps": steps,
                "start_time": 0.0,
                "end_time": 25.0,
                "service_starts": [12.5],
                "waiting_time": 0.0,
            }
        ],
        "summary": {"makespan": 25.0, "total_length": 25.0, "mean_length": 25.0, "objective": 25.0},
        "unassigned": [],
    }
    browser.execute_script("window.gnpnViewer.show(arguments[0], arguments[1]);", request, answer)
    points, xy = browser.execute_script(
        "var v = window.gnpnViewer.view; return [v.routes[0].points, v.taskXY];"
    )
    depot = points[0]
    assert points == [depot, xy[1], xy[0], xy[2], depot]
    (link,) = browser.find_elements(By.CSS_SELECTOR, "#drawing path.shipment-link")
    assert link.get_attribute("data-shipment-id") == "s"
    start = link.get_attribute("d").split("L")[0]
    assert start == f"M{round(xy[1][0], 2):g} {round(xy[1][1], 2):g}"
    tip = _hover_task(browser, 0)
    assert "stop 2 of 3" in tip and "load after the stop [2] of capacity [2]" in tip, tip
    tip = _hover_task(browser, 2)
    assert "delivery of shipment s · amount [2]" in tip and "arrival time 16.700" in tip, tip
    # the schedule strip has a service block per stop, shipment stops included, in order
    blocks = browser.find_elements(By.CSS_SELECTOR, "#gantt rect.g-service")
    assert [b.get_attribute("data-task-id") for b in blocks] == ["s", "a", "s"]
    assert [float(b.get_attribute("data-start")) for b in blocks] == [8.25, 12.5, 16.7]
    bars = browser.find_elements(By.CSS_SELECTOR, "#gantt rect.g-window")
    assert [(b.get_attribute("data-task-id"), b.get_attribute("data-node")) for b in bars] == [
        ("a", "0"),
        ("s", "2"),
    ]


def test_a_carried_shipment_starts_its_link_where_its_robot_starts(viewer_server, browser):
    """A shipment in robots[].carrying was picked up before the plan: its pickup is drawn at
    its robot's start (its link runs from there to the drop the route serves) and the hover
    says it is on board from the start."""
    _open(browser, viewer_server.url)
    request = {
        "robots": [
            {"id": "r", "depot": [0, 0], "start": [2, 1], "capacity": [2], "carrying": ["s"]}
        ],
        "tasks": [{"id": "a", "location": [5, 5]}],
        "shipments": [
            {
                "id": "s",
                "amount": [1],
                "pickup": {"location": [9, 9]},
                "delivery": {"location": [8, 2]},
            }
        ],
    }
    answer = _api_answer(viewer_server.url, json.dumps(request))
    assert [step["type"] for step in answer["routes"][0]["steps"]].count("pickup") == 0
    browser.execute_script("window.gnpnViewer.show(arguments[0], arguments[1]);", request, answer)
    xy, start = browser.execute_script(
        "var v = window.gnpnViewer.view; return [v.taskXY, v.project([2, 1])];"
    )
    assert xy[1] == start  # the pickup point is the robot's start, not (9, 9)
    (link,) = browser.find_elements(By.CSS_SELECTOR, "#drawing path.shipment-link")
    assert (
        link.get_attribute("d").split("L")[0] == f"M{round(start[0], 2):g} {round(start[1], 2):g}"
    )
    tip = _hover_task(browser, 2)
    assert "delivery of shipment s" in tip, tip
    tip = _hover_task(browser, 1)
    assert "on board robot r from its start" in tip, tip
