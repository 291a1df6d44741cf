"""Prometheus metrics, in one process and aggregated over several workers."""

from __future__ import annotations

import os
import subprocess
import sys

from service.api.metrics import MULTIPROCESS_ENV, ApiMetrics

from .helpers import REPO


def test_each_app_has_its_own_registry():
    """Two ApiMetrics never share values (tests build many apps in one process)."""
    first, second = ApiMetrics(), ApiMetrics()
    first.observe_request("GET", "/healthz", 200, 0.01)
    assert 'route="/healthz"' in first.render()[0].decode()
    assert 'route="/healthz"' not in second.render()[0].decode()


def test_solve_observations_fill_stage_and_size_histograms():
    """Every stage in the timings lands in gnpn_solve_stage_seconds; sizes in their histograms."""
    metrics = ApiMetrics()
    metrics.observe_solve(
        {
            "inference_ms": 2.0,
            "routing_ms": 30.0,
            "search_ms": 0.0,
            "total_ms": 32.0,
            "queue_ms": 1.0,
        },
        num_tasks=120,
        num_robots=6,
    )
    text, content_type = metrics.render()
    text = text.decode()
    assert content_type.startswith("text/plain")
    assert 'gnpn_solve_stage_seconds_sum{stage="routing"} 0.03' in text
    assert 'gnpn_problem_tasks_bucket{le="200.0"} 1.0' in text
    assert 'gnpn_problem_tasks_bucket{le="100.0"} 0.0' in text
    assert "gnpn_problem_robots_sum 6.0" in text


def test_workers_are_aggregated_in_multiprocess_mode(tmp_path):
    """With PROMETHEUS_MULTIPROC_DIR, a scrape of any worker counts every worker's requests."""
    env = {**os.environ, MULTIPROCESS_ENV: str(tmp_path)}
    worker = (
        "from service.api.metrics import ApiMetrics\n"
        "ApiMetrics().observe_request('POST', '/allocate', 200, 0.1)\n"
    )
    for _ in range(2):  # two worker processes, one request each
        subprocess.run([sys.executable, "-c", worker], env=env, cwd=REPO, check=True, timeout=600)
    scrape = (
        "from service.api.metrics import ApiMetrics\nprint(ApiMetrics().render()[0].decode())\n"
    )
    completed = subprocess.run(
        [sys.executable, "-c", scrape],
        env=env,
        cwd=REPO,
        check=True,
        timeout=600,  # a hang guard: a loaded machine imports slowly
        capture_output=True,
        text=True,
    )
    assert (
        'gnpn_http_requests_total{method="POST",route="/allocate",status="200"} 2.0'
        in completed.stdout
    )
