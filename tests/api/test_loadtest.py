"""The bounded load script, with a small N, against the real server."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from service.api.loadtest import main, request_bodies, rss_kib

from .helpers import REPO


def test_the_load_script_reports_latency_throughput_errors_and_memory(server):
    """N requests at concurrency C: all succeed; p50 <= p99; RSS before and after reported."""
    completed = subprocess.run(
        [
            sys.executable,
            "-m",
            "service.api.loadtest",
            "--url",
            server.url,
            "--requests",
            "40",
            "--concurrency",
            "4",
            "--tasks",
            "30",
            "--robots",
            "3",
            "--warmup",
            "2",
            "--pid",
            str(server.process.pid),
            "--json",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert completed.returncode == 0, completed.stdout + completed.stderr
    report = json.loads(completed.stdout)
    assert report["requests"] == 40 and report["ok"] == 40 and report["errors"] == 0
    assert 0 < report["latency_ms"]["p50"] <= report["latency_ms"]["p99"]
    assert report["throughput_rps"] > 0
    assert report["rss_before"]["process_kib"] > 10_000
    assert report["rss_after"]["with_children_kib"] >= report["rss_after"]["process_kib"]


def test_errors_make_the_script_fail(server):
    """Every non-200 counts as an error, by kind, and the exit status says so."""
    completed = subprocess.run(
        [
            sys.executable,
            "-m",
            "service.api.loadtest",
            "--url",
            server.url + "/nowhere",
            "--requests",
            "5",
            "--concurrency",
            "2",
            "--warmup",
            "0",
            "--json",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert completed.returncode == 1
    report = json.loads(completed.stdout)
    assert report["errors"] == 5 and report["errors_by_kind"] == {"http_404": 5}


def test_the_script_refuses_to_run_unbounded():
    """Without --requests or --duration it exits with a usage error instead of running forever."""
    with pytest.raises(SystemExit) as caught:
        main(["--url", "http://127.0.0.1:9"])
    assert caught.value.code == 2


def test_bodies_are_seeded_and_follow_the_contract():
    """The request pool is the same for the same seed, with robots, tasks and options."""
    first, again = request_bodies(3, 10, 2, 7, 0), request_bodies(3, 10, 2, 7, 0)
    assert first == again
    body = json.loads(first[0])
    assert len(body["robots"]) == 2 and len(body["tasks"]) == 10
    assert body["options"] == {"time_limit_ms": 0, "seed": 0}


def test_rss_includes_children():
    """rss_kib counts a process and its descendants."""
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(5)"])
    try:
        import os

        memory = rss_kib(os.getpid())
        assert memory["with_children_kib"] > memory["process_kib"] > 0
    finally:
        child.kill()
        child.wait()
