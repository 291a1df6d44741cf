"""Tests of the HTTP driver's latency table against a stand-in service (tests/bench/conftest.py)."""

import json

import pytest

from service.api.schemas import AllocateRequest
from service.bench.http_driver import (
    drive,
    http_benchmark,
    latency_calls,
    percentiles,
    request_body,
    run_http,
)
from service.bench.runner import BenchmarkFailure
from service.core import instance_set


def test_request_body_follows_the_contract():
    """robots [{id, depot}], tasks [{id, location}], objective and options, as the API parses it."""
    problem = instance_set(3, 2, 1, seed=1)[0]
    raw = request_body(problem, time_limit_ms=250)
    body = json.loads(raw)
    assert [r["id"] for r in body["robots"]] == ["r0", "r1"]
    assert [t["id"] for t in body["tasks"]] == ["t0", "t1", "t2"]
    assert body["tasks"][2]["location"] == problem.tasks[2].tolist()
    assert body["options"] == {"time_limit_ms": 250, "seed": 0}
    assert body["objective"] == {"makespan_weight": 0.9}
    parsed = AllocateRequest.model_validate_json(raw)
    assert parsed.options.time_limit_ms == 250 and parsed.options.samples == 0


def test_percentiles_are_numpy_linear_with_max_and_mean():
    """The one percentile function: p50/p90/p99 interpolate linearly; no values give {}."""
    assert percentiles([4.0, 1.0, 3.0, 2.0]) == pytest.approx(
        {"p50": 2.5, "p90": 3.7, "p99": 3.97, "max": 4.0, "mean": 2.5}
    )
    assert percentiles([]) == {}


def test_driver_sends_the_api_key_as_a_bearer_token(stand_in):
    """--api-key reaches the service as Authorization: Bearer KEY on every request."""
    service = stand_in()
    calls = latency_calls(instance_set(5, 2, 3, seed=2), 0)
    result = drive(service.url, calls, concurrency=2, api_key="s3cret")
    assert len(result.outcomes) == 3 and not result.errors
    assert [h["authorization"] for h in service.headers] == ["Bearer s3cret"] * 3


def test_driver_measures_latency_per_size_and_concurrency(stand_in):
    """Each (mode, size, concurrency) gets its requests, percentiles and throughput."""
    service = stand_in()
    results = http_benchmark(
        service.url,
        sizes=((20, 3), (40, 4)),
        requests=6,
        refine_ms=50,
        refine_requests=3,
        concurrencies=(1, 3),
        warmup=1,
        progress=False,
    )
    keys = [(r.mode, r.num_tasks, r.concurrency) for r in results]
    assert keys == [
        ("fast path", 20, 1),
        ("fast path", 20, 3),
        ("fast path", 40, 1),
        ("fast path", 40, 3),
        ("refine", 20, 1),
        ("refine", 20, 3),
        ("refine", 40, 1),
        ("refine", 40, 3),
    ]
    assert [r.requests for r in results] == [6, 6, 6, 6, 3, 3, 3, 3]
    for r in results:
        assert 0 < r.p50_ms <= r.p99_ms
        assert r.requests_per_second > 0 and r.mean_makespan > 0
        assert r.server_total_ms_p50 is not None


def test_an_invalid_answer_fails_the_http_benchmark(stand_in):
    """A service that loses a task is caught, not timed."""
    service = stand_in(drop_a_task=True)
    with pytest.raises(BenchmarkFailure, match="exactly once"):
        http_benchmark(
            service.url,
            sizes=((10, 2),),
            requests=2,
            refine_ms=0,
            concurrencies=(1,),
            warmup=0,
            progress=False,
        )
    assert len(service.headers) == 1  # stopped at the first invalid answer


def test_a_non_200_fails_the_http_benchmark_with_the_status(stand_in):
    """The latency table refuses to time errors: a 404 stops it with the status and body."""
    service = stand_in()
    with pytest.raises(BenchmarkFailure, match="HTTP 404"):
        http_benchmark(
            service.url + "/nowhere",
            sizes=((10, 2),),
            requests=2,
            refine_ms=0,
            concurrencies=(1,),
            warmup=1,
            progress=False,
        )


def test_http_report_states_the_targets(tmp_path, stand_in):
    """http.md shows each fast-path target with the measured p50 and a verdict."""
    service = stand_in()
    data = run_http(
        service.url,
        out_dir=tmp_path,
        model_path=tmp_path / "none",
        command="test",
        progress=False,
        sizes=((50, 5),),
        requests=4,
        refine_ms=0,
        concurrencies=(1,),
        warmup=1,
        api_key="not-recorded",
    )
    text = (tmp_path / "http.md").read_text()
    assert "| 50, 5 | ≤ 10 ms |" in text and "| 1000, 10 | ≤ 250 ms | not measured |" in text
    assert data["policy_forward"] == [] and "no checkpoint" in data["policy_forward_skipped"]
    recorded = json.loads((tmp_path / "http.json").read_text())
    assert recorded["load"][0]["requests"] == 4 and recorded["load"][0]["num_tasks"] == 50
    assert recorded["options"]["sizes"] == [[50, 5]] and "api_key" not in recorded["options"]
