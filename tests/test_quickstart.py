"""The first-time experience as a new user has it: a fresh clone with no venv, `make run`, the
README's request, the viewer in headless Chromium, then Ctrl-C (docs/development.md,
"First-time experience").

The clone is of the commit checked out here (HEAD): uncommitted changes are not in it. Its venv
is made by the Makefile itself, with this machine's pip configuration and nothing else, so the
run takes minutes; the only time limits are generous ones that catch hangs.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

REPO = Path(__file__).resolve().parents[1]
#: The body sent when the README's `curl` example names none (`--data @FILE` or inline JSON).
DEFAULT_REQUEST = "examples/single_depot.json"
#: From `make run` to a ready server: creating the venv installs everything (minutes; a
#: couple of them on an idle 2-core machine, several times that at load 10). Only catches a hang.
READY_TIMEOUT_S = 1500.0
#: From Ctrl-C to make's exit: the server drains and stops its workers (seconds).
EXIT_TIMEOUT_S = 120.0
CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
CHROMIUM_FLAGS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage")
#: Variables of the shell running the tests that a new user's shell does not have: the test
#: venv, an enclosing make (`make test`), the service's settings.
INHERITED = re.compile(r"^(VIRTUAL_ENV|PYTHONHOME|PYTHONPATH|MAKEFLAGS|MFLAGS|MAKELEVEL|GNPN_.*)$")

pytestmark = pytest.mark.timeout(READY_TIMEOUT_S + 300)


@dataclass
class FirstRun:
    """What one new user's session produced, step by step (each test reads its part)."""

    clone: Path
    port: int
    request_source: str = ""
    request: dict = field(default_factory=dict)
    readyz: httpx.Response | None = None
    answer: httpx.Response | None = None
    viewer: dict | None = None
    viewer_skipped: str = ""
    make_status: int | None = None
    log: str = ""
    seconds: dict[str, float] = field(default_factory=dict)


def _git(*args: str, cwd: Path) -> str:
    done = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"git {' '.join(args)}: {done.stderr}"
    return done.stdout.strip()


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _new_user_env() -> dict[str, str]:
    """This shell's environment (pip's configuration included) without the test venv."""
    env = {k: v for k, v in os.environ.items() if not INHERITED.match(k)}
    venv_bin = str(Path(sys.prefix) / "bin")
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", "").split(os.pathsep) if p != venv_bin)
    return env


def readme_request(clone: Path) -> tuple[str, bytes]:
    """The body of the README's first `curl` to /allocate: its `--data @FILE` (or `-d`) file
    or inline JSON; ``DEFAULT_REQUEST`` when the README has no such example."""
    text = (clone / "README.md").read_text(encoding="utf-8")
    for command in re.findall(r"^curl\b(?:[^\n]*\\\n)*[^\n]*", text, flags=re.M):
        words = shlex.split(command.replace("\\\n", " "))
        if not any(w.split("?")[0].endswith("/allocate") for w in words):
            continue
        for flag, value in zip(words, words[1:]):
            if flag in ("-d", "--data", "--data-binary", "--data-raw"):
                if value.startswith("@"):
                    return f"README.md: curl --data {value}", (clone / value[1:]).read_bytes()
                return "README.md: curl's inline body", value.encode()
    return DEFAULT_REQUEST, (clone / DEFAULT_REQUEST).read_bytes()


def _wait_ready(url: str, make: subprocess.Popen[bytes], log: Path) -> httpx.Response:
    deadline = time.monotonic() + READY_TIMEOUT_S
    while time.monotonic() < deadline:
        if make.poll() is not None:
            pytest.fail(f"make run exited {make.returncode} before /readyz:\n{_tail(log)}")
        try:
            response = httpx.get(url + "/readyz", timeout=30)
            if response.status_code == 200:
                return response
        except httpx.TransportError:
            pass  # not listening yet (still installing or loading the model)
        time.sleep(1.0)
    pytest.fail(f"no ready /readyz within {READY_TIMEOUT_S:.0f} s:\n{_tail(log)}")


def _tail(log: Path, lines: int = 60) -> str:
    return "\n".join(log.read_text(encoding="utf-8", errors="replace").splitlines()[-lines:])


def _viewer(url: str) -> dict:
    """Open / in headless Chromium, run the example it shows, read what it drew."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    def state(driver, *states: str, timeout: float) -> str:
        def current(d):
            value = d.find_element(By.TAG_NAME, "body").get_attribute("data-state")
            return value if value in states else None

        return str(WebDriverWait(driver, timeout, poll_frequency=0.1).until(current))

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    with tempfile.TemporaryDirectory(prefix="gnpn-quickstart-chromium-") as profile:
        options.add_argument(f"--user-data-dir={profile}")
        driver = webdriver.Chrome(
            service=Service(executable_path=str(CHROMEDRIVER)), options=options
        )
        try:
            driver.get(url + "/")
            opened = state(driver, "ready", "error", timeout=120)
            request = json.loads(driver.find_element(By.ID, "request").get_attribute("value"))
            driver.find_element(By.ID, "run").click()
            state(driver, "running", "done", "error", timeout=60)
            finished = state(driver, "done", "error", timeout=300)
            drawn = driver.find_elements(By.CSS_SELECTOR, "#drawing [data-robot-id]")
            return {
                "opened": opened,
                "finished": finished,
                "error": driver.find_element(By.ID, "error").text,
                "robots": sorted(r["id"] for r in request["robots"]),
                "drawn": sorted(str(e.get_attribute("data-robot-id")) for e in drawn),
            }
        finally:
            driver.quit()


@pytest.fixture(scope="module")
def first_run() -> Iterator[FirstRun]:
    """Clone HEAD, `make run` in the background, the README's request, the viewer, Ctrl-C."""
    if shutil.which("git") is None or shutil.which("make") is None:
        pytest.skip("the first-time experience needs git and make")
    if not (REPO / ".git").exists():
        pytest.skip("not a git checkout: there is nothing to clone")
    head = _git("rev-parse", "HEAD", cwd=REPO)
    root = Path(tempfile.mkdtemp(prefix="gnpn-quickstart-"))
    try:
        clone = root / "gnpn"
        t0 = time.monotonic()
        # What a new user runs, `git clone`, then the very commit checked out here (HEAD of
        # this worktree, possibly not a branch's tip).
        _git("clone", "--quiet", "--no-checkout", str(REPO), str(clone), cwd=root)
        _git("fetch", "--quiet", "origin", "HEAD", cwd=clone)
        _git("checkout", "--quiet", "--detach", "FETCH_HEAD", cwd=clone)
        assert _git("rev-parse", "HEAD", cwd=clone) == head
        assert not (clone / ".venv").exists()
        run = FirstRun(clone=clone, port=_free_port())
        url = f"http://127.0.0.1:{run.port}"
        log = root / "make-run.log"
        with log.open("wb") as out:
            # Its own process group, as a terminal gives `make run`: Ctrl-C signals the group.
            make = subprocess.Popen(
                ["make", "run", "HOST=127.0.0.1", f"PORT={run.port}"],
                cwd=clone,
                env=_new_user_env(),
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        try:
            run.readyz = _wait_ready(url, make, log)
            run.seconds["clone to ready"] = time.monotonic() - t0
            run.request_source, body = readme_request(clone)
            run.request = json.loads(body)
            run.answer = httpx.post(
                url + "/allocate",
                content=body,
                headers={"Content-Type": "application/json"},
                timeout=300,
            )
            if os.access(CHROMIUM, os.X_OK) and os.access(CHROMEDRIVER, os.X_OK):
                run.viewer = _viewer(url)
            else:
                run.viewer_skipped = "chromium/chromedriver not installed: run make browser as root"
            os.killpg(make.pid, signal.SIGINT)  # Ctrl-C
            run.make_status = make.wait(timeout=EXIT_TIMEOUT_S)
            run.seconds["total"] = time.monotonic() - t0
        finally:
            if make.poll() is None:
                os.killpg(make.pid, signal.SIGKILL)
                make.wait()
        run.log = log.read_text(encoding="utf-8", errors="replace")
        print(f"first-time experience: {run.seconds} (request: {run.request_source})")
        yield run
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_a_fresh_clone_installs_and_serves(first_run):
    """`make run` in a clone with no venv installs from the lock and answers /readyz."""
    assert first_run.readyz is not None and first_run.readyz.json()["status"] == "ready"
    assert "-r requirements/dev.txt" in first_run.log  # the lock, not a fresh resolution
    assert (first_run.clone / ".venv" / ".installed").is_file()


def test_the_readme_request_is_answered(first_run):
    """The README's request: 200, a route per robot in request order, every task once."""
    assert first_run.answer is not None
    assert first_run.answer.status_code == 200, first_run.answer.text
    answer, request = first_run.answer.json(), first_run.request
    assert [r["robot_id"] for r in answer["routes"]] == [r["id"] for r in request["robots"]]
    visited = [task for route in answer["routes"] for task in route["task_ids"]]
    assert sorted(visited) == sorted(t["id"] for t in request["tasks"])
    assert answer["unassigned"] == []


def test_the_viewer_runs_in_chromium(first_run):
    """/ opens in headless Chromium, runs its first example and draws one route per robot."""
    if first_run.viewer is None:
        pytest.skip(first_run.viewer_skipped)
    viewer = first_run.viewer
    assert viewer["opened"] == "ready", viewer["error"]
    assert viewer["finished"] == "done", viewer["error"]
    assert viewer["drawn"] == viewer["robots"]


def test_ctrl_c_stops_the_server_cleanly(first_run):
    """Ctrl-C (SIGINT to make's process group): the server drains and exits 0 and nothing
    prints a traceback. GNU make itself always ends by re-raising the SIGINT it got (a shell
    shows 130) and says `make: *** [...] Error N` (or `Interrupt`) only when its recipe, the
    server, did not exit 0: no such line is the server's exit status 0."""
    assert first_run.make_status in (0, -signal.SIGINT)
    assert "make: ***" not in first_run.log, first_run.log[-3000:]
    assert "Traceback" not in first_run.log, first_run.log[-6000:]
    assert "Finished server process" in first_run.log
