"""The endpoints against the in-process app (lifespan running, random-weight checkpoint)."""

from __future__ import annotations

import numpy as np
import pytest

from .helpers import allocate_body, assert_problem, assert_valid_answer

CONTRACT_EXAMPLE = {
    "robots": [{"id": "r1", "depot": [0.50, 0.50]}, {"id": "r2", "depot": [0.50, 0.50]}],
    "tasks": [{"id": "t1", "location": [0.10, 0.90]}, {"id": "t2", "location": [0.70, 0.20]}],
    "objective": {"makespan_weight": 0.9},
    "options": {"time_limit_ms": 0, "seed": 0},
}


def test_allocate_answers_the_contract_example(client, model_card):
    """The design's example request gets the design's response shape with consistent numbers."""
    response = client.post("/allocate", json=CONTRACT_EXAMPLE)
    assert response.status_code == 200
    assert response.headers["content-type"] == "application/json"
    answer = response.json()
    assert set(answer) == {
        "routes",
        "unassigned",
        "summary",
        "model",
        "computing_times",
        "search_stats",
    }
    assert answer["unassigned"] == []
    assert {"robot_id", "task_ids", "length", "duration", "arrival_times"} == set(
        answer["routes"][0]
    )
    assert set(answer["summary"]) == {
        "makespan",
        "total_length",
        "mean_length",
        "total_duration",
        "objective",
    }
    assert answer["model"] == {
        "name": "gnpn",
        "version": model_card["version"],
        "sha256": model_card["weights_sha256"],
        "allocated_by": "gnpn",  # the paper's problem: the policy's proposal alone
    }
    assert_valid_answer(CONTRACT_EXAMPLE, answer)
    assert answer["search_stats"] is None  # the fast path runs no search


def test_a_refined_answer_says_what_its_search_did(client):
    """With a time limit and max_iterations the answer reports exactly those iterations."""
    body = {**CONTRACT_EXAMPLE, "options": {"time_limit_ms": 5000, "max_iterations": 7}}
    answer = client.post("/allocate", json=body).json()
    stats = answer["search_stats"]
    assert stats["iterations"] == 7
    assert 0 <= stats["improvements"] <= 7
    assert stats["search_seconds"] > 0 and stats["ms_per_iteration"] > 0
    assert stats["helper_won"] is False


def test_allocate_defaults_objective_and_options(client):
    """Only robots and tasks are required; the objective weight defaults to 0.9."""
    body = {"robots": CONTRACT_EXAMPLE["robots"], "tasks": CONTRACT_EXAMPLE["tasks"]}
    response = client.post("/allocate", json=body)
    assert response.status_code == 200
    assert_valid_answer(body, response.json())
    assert response.json()["search_stats"] is None  # the default time limit: the fast path


def _body(depots, tasks, ids=None):
    task_ids = ids or [f"t{i}" for i in range(len(tasks))]
    return {
        "robots": [{"id": f"r{j}", "depot": list(map(float, d))} for j, d in enumerate(depots)],
        "tasks": [
            {"id": i, "location": list(map(float, p))} for i, p in zip(task_ids, tasks, strict=True)
        ],
    }


_rng = np.random.default_rng(5)
UNUSUAL_VALID = {
    "zero tasks": _body([[0, 0], [1, 1]], []),
    "one robot": _body([[0.5, 0.5]], _rng.random((20, 2))),
    "more robots than tasks": _body(_rng.random((9, 2)), _rng.random((3, 2))),
    "all tasks at one point": _body([[0, 0], [0, 0]], [[3, 4]] * 15),
    "tasks on the depot": _body([[2, 2], [5, 5]], [[2, 2]] * 6 + [[5, 5]] * 4),
    "everything at one point": _body([[1, 1]] * 3, [[1, 1]] * 7),
    "huge scale": _body(_rng.random((3, 2)) * 1e12, _rng.random((30, 2)) * 1e12),
    "far from the origin": _body(1e14 + _rng.random((2, 2)), 1e14 + _rng.random((25, 2))),
    "tiny scale": _body(_rng.random((3, 2)) * 1e-9, _rng.random((30, 2)) * 1e-9),
    "negative coordinates": _body(-_rng.random((2, 2)) * 50, -_rng.random((20, 2)) * 50),
    "collinear tasks": _body([[0, 0]], [[x, 2 * x] for x in range(12)]),
    "one depot per robot": _body(_rng.random((4, 2)), _rng.random((40, 2))),
    "longest ids": _body(
        [[0, 0]], _rng.random((4, 2)), ids=[c * 256 for c in ("a", "é", "🤖", "\x00")]
    ),
    "odd but valid ids": _body([[0, 0]], _rng.random((4, 2)), ids=[" ", "/", "~0", '"}']),
}


@pytest.mark.parametrize("body", UNUSUAL_VALID.values(), ids=UNUSUAL_VALID.keys())
def test_unusual_valid_problems_succeed(client, body):
    """Degenerate but valid problems get a valid answer, never an error."""
    response = client.post("/allocate", json=body)
    assert response.status_code == 200, response.text
    assert_valid_answer(body, response.json())


def test_zero_tasks_means_empty_routes(client):
    """With no task every robot has task_ids [] and length 0."""
    answer = client.post("/allocate", json=UNUSUAL_VALID["zero tasks"]).json()
    assert [r["task_ids"] for r in answer["routes"]] == [[], []]
    assert [r["length"] for r in answer["routes"]] == [0.0, 0.0]
    assert answer["summary"]["makespan"] == 0.0


def test_ids_are_echoed_exactly(client):
    """Client ids come back byte for byte, including non-ASCII and JSON-special characters."""
    body = UNUSUAL_VALID["longest ids"]
    answer = client.post("/allocate", json=body).json()
    assert sorted(answer["routes"][0]["task_ids"]) == sorted(t["id"] for t in body["tasks"])


def test_fast_path_repeats_itself(client):
    """The same request twice gives the same routes and lengths."""
    body = allocate_body(num_tasks=60, num_robots=4, seed=2, multi_depot=True)
    first, second = (client.post("/allocate", json=body).json() for _ in range(2))
    assert first["routes"] == second["routes"]
    assert first["summary"] == second["summary"]


def test_refine_with_fixed_iterations_repeats_itself(client):
    """A refined answer with max_iterations is reproducible, and no worse than the fast path."""
    # a limit never reached (the default cap): the 30 iterations end both searches
    body = allocate_body(
        num_tasks=40, num_robots=3, seed=4, time_limit_ms=30_000, max_iterations=30
    )
    first, second = (client.post("/allocate", json=body).json() for _ in range(2))
    assert first["routes"] == second["routes"]
    assert_valid_answer(body, first)
    fast = client.post("/allocate", json={**body, "options": {"time_limit_ms": 0}}).json()
    assert first["summary"]["objective"] <= fast["summary"]["objective"] + 1e-9


def test_time_limit_bounds_the_request(client):
    """A refining request without max_iterations searches and stops at its time limit (the
    bound is generous: only a search that ignores its limit fails; the overrun itself is
    timing: `gnpn bench` reports it as "p99 (wall − limit)")."""
    body = allocate_body(num_tasks=300, num_robots=5, seed=6, time_limit_ms=300)
    response = client.post("/allocate", json=body)
    assert response.status_code == 200
    assert_valid_answer(body, response.json())
    times = response.json()["computing_times"]
    assert times["search_ms"] > 0
    assert times["total_ms"] < 300 + 30_000


def test_healthz_is_always_up(client):
    """/healthz says ok."""
    response = client.get("/healthz")
    assert response.status_code == 200 and response.json() == {"status": "ok"}


def test_readyz_names_the_served_model(client, model_card):
    """/readyz is 200 with the model once the model is loaded and the probe passed."""
    response = client.get("/readyz")
    assert response.status_code == 200
    assert response.json() == {
        "status": "ready",
        "model": {
            "name": "gnpn",
            "version": model_card["version"],
            "sha256": model_card["weights_sha256"],
        },
    }


def test_models_serves_the_card(client, model_card):
    """/models lists the served checkpoint with its whole model card."""
    response = client.get("/models")
    assert response.status_code == 200
    (served,) = response.json()["models"]
    assert served["name"] == "gnpn" and served["sha256"] == model_card["weights_sha256"]
    assert served["version"] == model_card["version"]
    assert served["card"]["architecture"] == model_card["architecture"]
    assert served["card"]["training"] == model_card["training"]


def test_metrics_count_requests_stages_and_sizes(client):
    """/metrics has request counts by route, per-stage solve times and problem sizes."""
    client.post("/allocate", json=allocate_body(num_tasks=12, num_robots=3))
    client.post("/allocate", json={"robots": []})
    text = client.get("/metrics").text
    assert 'gnpn_http_requests_total{method="POST",route="/allocate",status="200"} 1.0' in text
    assert 'gnpn_http_requests_total{method="POST",route="/allocate",status="422"} 1.0' in text
    assert 'gnpn_errors_total{code="invalid_input"} 1.0' in text
    for stage in ("inference", "routing", "search", "total", "queue"):
        assert f'gnpn_solve_stage_seconds_count{{stage="{stage}"}} 1.0' in text
    assert 'gnpn_problem_tasks_bucket{le="20.0"} 1.0' in text
    assert 'gnpn_problem_tasks_bucket{le="10.0"} 0.0' in text
    assert "gnpn_problem_robots_sum 3.0" in text
    assert "gnpn_ready 1.0" in text
    assert 'gnpn_model_info{name="gnpn"' in text


def test_unknown_route_is_a_problem(client):
    """An unknown path is a problem+json 404, a wrong method a 405, and neither is a label."""
    assert_problem(client.get("/nowhere"), 404, "not_found")
    assert_problem(client.get("/allocate"), 405, "method_not_allowed")
    text = client.get("/metrics").text
    assert 'route="unmatched",status="404"' in text
    assert "/nowhere" not in text
