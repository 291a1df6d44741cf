"""The job endpoints in-process, on a real SQLite file: submit, poll, cancel, list, limits."""

from __future__ import annotations

import json
import time

import pytest

from .helpers import allocate_body, assert_problem, assert_valid_answer, heuristic_loader

#: Generous: only catches a hang (no verdict depends on speed).
HANG_S = 120
#: A time limit no solve here reaches: max_iterations ends the searches whose answers are
#: compared, so the answer is the same on a loaded machine.
NEVER_REACHED_MS = 300_000


def wait_for(client, job_id, done, timeout=HANG_S):
    deadline = time.monotonic() + timeout
    while True:
        job = client.get(f"/jobs/{job_id}").json()
        if done(job):
            return job
        assert time.monotonic() < deadline, f"job stuck: {job}"
        time.sleep(0.05)


def finished(job):
    return job["status"] in ("succeeded", "failed", "cancelled")


@pytest.fixture
def jobs_client(make_client):
    with make_client(
        solver_loader=heuristic_loader(),
        job_heartbeat_s=0.1,
        job_poll_s=0.2,
        max_time_limit_ms=NEVER_REACHED_MS,  # /allocate answers the same body for comparison
    ) as c:
        yield c


def test_a_job_answers_exactly_what_allocate_answers(jobs_client):
    """202 with Location, then succeeded with attempts 1 and a result equal to /allocate's
    answer to the same body (fixed iterations), progress stating the result's objective."""
    body = allocate_body(num_tasks=40, num_robots=3, seed=5, time_limit_ms=NEVER_REACHED_MS)
    body["options"]["max_iterations"] = 40
    response = jobs_client.post("/jobs", json=body)
    assert response.status_code == 202
    created = response.json()
    assert response.headers["location"] == f"/jobs/{created['id']}"
    assert created["status"] == "queued" and created["created_at"].endswith("Z")
    job = wait_for(jobs_client, created["id"], finished)
    assert job["status"] == "succeeded" and job["attempts"] == 1 and job["error"] is None
    assert job["started_at"] and job["finished_at"]
    direct = jobs_client.post("/allocate", json=body).json()
    assert_valid_answer(body, job["result"])
    assert job["result"]["routes"] == direct["routes"]
    assert job["result"]["summary"] == direct["summary"]
    assert job["progress"]["best_objective"] == direct["summary"]["objective"]


def test_a_running_job_reports_progress_and_a_cancel_keeps_its_best_plan(jobs_client):
    """While the search runs the progress shows a plan (its objective never rises); DELETE
    stops it and the best plan so far is the result, status cancelled; DELETE again is the
    same answer."""
    body = allocate_body(num_tasks=80, num_robots=4, seed=2, time_limit_ms=600_000)
    job_id = jobs_client.post("/jobs", json=body).json()["id"]
    seen = []
    deadline = time.monotonic() + HANG_S
    # At least three samples, the last written by a later heartbeat than the first: on a
    # loaded machine several polls may read the same heartbeat's progress.
    while len(seen) < 3 or seen[-1]["elapsed_ms"] <= seen[0]["elapsed_ms"]:
        job = jobs_client.get(f"/jobs/{job_id}").json()
        if job["status"] == "running" and job["progress"]["best_objective"] is not None:
            seen.append(job["progress"])
        assert time.monotonic() < deadline and not finished(job)
        time.sleep(0.15)
    objectives = [p["best_objective"] for p in seen]
    assert objectives == sorted(objectives, reverse=True)
    assert seen[-1]["elapsed_ms"] > seen[0]["elapsed_ms"]
    cancelled = jobs_client.delete(f"/jobs/{job_id}")
    assert cancelled.status_code == 200
    job = wait_for(jobs_client, job_id, finished)
    assert job["status"] == "cancelled" and job["error"] is None
    assert_valid_answer(body, job["result"])
    assert job["result"]["summary"]["objective"] <= objectives[0] + 1e-9
    again = jobs_client.delete(f"/jobs/{job_id}").json()
    assert again["status"] == "cancelled" and again["result"] == job["result"]


def test_invalid_bodies_never_become_jobs(make_client):
    """The synchronous 4xx of /allocate (422 with a pointer, 415, 400, 413) and nothing stored;
    a time limit above /allocate's cap but within the job cap is accepted, above it 422."""
    with make_client(
        solver_loader=heuristic_loader(), job_workers=0, max_tasks=50, max_job_time_limit_ms=90_000
    ) as client:
        body = allocate_body(num_tasks=5, num_robots=2)
        bad = {**body, "robots": []}
        problem = assert_problem(client.post("/jobs", json=bad), 422, "invalid_input")
        assert problem["errors"][0]["pointer"] == "/robots"
        assert_problem(
            client.post("/jobs", content=b"{}", headers={"content-type": "text/plain"}),
            415,
            "unsupported_media_type",
        )
        assert_problem(
            client.post("/jobs", content=b"{", headers={"content-type": "application/json"}),
            400,
            "malformed_json",
        )
        assert_problem(
            client.post("/jobs", json=allocate_body(num_tasks=51)), 413, "too_many_tasks"
        )
        too_long = allocate_body(num_tasks=5, time_limit_ms=90_001)
        assert_problem(client.post("/jobs", json=too_long), 422, "invalid_input")
        assert client.get("/jobs").json() == {"jobs": [], "next_cursor": None}
        long_enough = allocate_body(num_tasks=5, time_limit_ms=90_000)
        assert client.post("/jobs", json=long_enough).status_code == 202
        assert_problem(client.post("/allocate", json=long_enough), 422, "invalid_input")


def test_idempotency_key_and_the_queue_bound(make_client):
    """Same key, same body: 200 with the same job; another body: 409. Beyond
    max_queued_jobs: 503 overloaded with Retry-After."""
    with make_client(solver_loader=heuristic_loader(), job_workers=0, max_queued_jobs=2) as c:
        body = allocate_body(num_tasks=5)
        first = c.post("/jobs", json=body, headers={"Idempotency-Key": "night-1"})
        again = c.post("/jobs", json=body, headers={"Idempotency-Key": "night-1"})
        assert (first.status_code, again.status_code) == (202, 200)
        assert again.json()["id"] == first.json()["id"]
        assert again.headers["location"] == first.headers["location"]
        other = allocate_body(num_tasks=6)
        conflict = c.post("/jobs", json=other, headers={"Idempotency-Key": "night-1"})
        assert_problem(conflict, 409, "idempotency_conflict")
        assert c.post("/jobs", json=other).status_code == 202
        full = c.post("/jobs", json=allocate_body(num_tasks=7))
        assert_problem(full, 503, "overloaded")
        assert full.headers["retry-after"]
        assert len(c.get("/jobs").json()["jobs"]) == 2


def test_list_pages_filters_and_unknown_jobs(make_client):
    """GET /jobs pages newest first without results; unknown id 404 job_not_found; a bad
    cursor 422."""
    with make_client(solver_loader=heuristic_loader(), job_poll_s=0.2) as c:
        ids = [
            c.post("/jobs", json=allocate_body(num_tasks=4, seed=k)).json()["id"] for k in (1, 2, 3)
        ]
        for job_id in ids:
            wait_for(c, job_id, finished)
        first = c.get("/jobs?limit=2").json()
        second = c.get(f"/jobs?limit=2&cursor={first['next_cursor']}").json()
        assert [j["id"] for j in first["jobs"] + second["jobs"]] == ids[::-1]
        assert second["next_cursor"] is None and "result" not in first["jobs"][0]
        assert len(c.get("/jobs?status=succeeded").json()["jobs"]) == 3
        assert c.get("/jobs?status=queued").json()["jobs"] == []
        assert_problem(c.get("/jobs?status=done"), 422, "invalid_input")
        assert_problem(c.get("/jobs?cursor=garbage"), 422, "invalid_input")
        assert_problem(c.get("/jobs/not-a-job"), 404, "job_not_found")
        assert_problem(c.delete("/jobs/not-a-job"), 404, "job_not_found")


def test_a_finished_job_past_its_ttl_is_expired_not_unknown(make_client):
    """A finished job answers 200 until its TTL has passed, then 404 job_expired (its
    tombstone, kept another TTL, says so rather than job_not_found)."""
    # The TTL is the window in which a poll must see the tombstone: long enough that a
    # loaded machine cannot stall the poll past it, and no verdict waits on a fixed sleep.
    ttl_s = 10.0
    with make_client(solver_loader=heuristic_loader(), job_ttl_s=ttl_s, job_poll_s=0.2) as c:
        job_id = c.post("/jobs", json=allocate_body(num_tasks=4, seed=1)).json()["id"]
        wait_for(c, job_id, finished)
        deadline = time.monotonic() + HANG_S
        while (response := c.get(f"/jobs/{job_id}")).status_code == 200:
            assert response.json()["status"] == "succeeded"
            assert time.monotonic() < deadline, "never expired"
            time.sleep(0.2)
        assert_problem(response, 404, "job_expired")


def test_a_job_whose_solve_fails_carries_the_code_allocate_gives(jobs_client):
    """allow_unassigned false with a task nobody can serve: /allocate's 422 infeasible is the
    failed job's error, problem+json with the same code and unassigned list."""
    body = {
        "robots": [{"id": "r", "depot": [0.0, 0.0]}],
        "tasks": [
            {"id": "ok", "location": [1.0, 1.0]},
            {"id": "odd", "location": [1.0, 0.0], "skills": ["weld"]},
        ],
        "options": {"allow_unassigned": False},
    }
    direct = assert_problem(jobs_client.post("/allocate", json=body), 422, "infeasible")
    job_id = jobs_client.post("/jobs", json=body).json()["id"]
    job = wait_for(jobs_client, job_id, finished)
    assert job["status"] == "failed" and job["result"] is None
    assert job["error"]["code"] == "infeasible" and job["error"]["status"] == 422
    assert job["error"]["unassigned"] == direct["unassigned"]


def test_job_endpoints_need_the_api_key(make_client):
    """With GNPN_API_KEY every job endpoint answers 401 without it."""
    with make_client(solver_loader=heuristic_loader(), api_key="k-7", job_workers=0) as c:
        body = allocate_body(num_tasks=4)
        assert_problem(c.post("/jobs", json=body), 401, "unauthorized")
        assert_problem(c.get("/jobs"), 401, "unauthorized")
        assert_problem(c.get("/jobs/x"), 401, "unauthorized")
        assert_problem(c.delete("/jobs/x"), 401, "unauthorized")
        keyed = c.post("/jobs", json=body, headers={"Authorization": "Bearer k-7"})
        assert keyed.status_code == 202


def test_metrics_count_jobs_and_readyz_checks_the_store(make_client, tmp_path):
    """gnpn_jobs by status, the queue length and the run-time histogram are exported; a
    store that cannot be opened makes /readyz 503 and a submission 503 store_unavailable."""
    with make_client(solver_loader=heuristic_loader(), job_poll_s=0.2) as c:
        job_id = c.post("/jobs", json=allocate_body(num_tasks=4)).json()["id"]
        wait_for(c, job_id, finished)
        # The counts come from the heartbeat thread, the run-time histogram from the job's
        # worker thread just after it stored the result: either may be read first.
        expected = (
            'gnpn_jobs{status="succeeded"} 1.0',
            "gnpn_job_queue_length 0.0",
            'gnpn_job_run_seconds_count{status="succeeded"} 1.0',
        )
        deadline = time.monotonic() + HANG_S
        while True:
            text = c.get("/metrics").text
            if all(line in text for line in expected):
                break
            assert time.monotonic() < deadline, text
            time.sleep(0.2)
        assert c.get("/readyz").status_code == 200
    (tmp_path / "blocked").write_text("a file where the data directory should be")
    with make_client(solver_loader=heuristic_loader(), data_dir=tmp_path / "blocked") as c:
        assert_problem(c.get("/readyz"), 503, "not_ready")
        failed = assert_problem(c.post("/jobs", json=allocate_body()), 503, "store_unavailable")
        assert "retry" in failed["detail"]
        assert c.post("/allocate", json=allocate_body()).status_code == 200


def test_a_matrix_request_round_trips_through_the_store(jobs_client):
    """examples/warehouse_one_way.json (one-way travel matrices) as a job: the stored form
    re-validates to the same request, and the result is /allocate's answer."""
    from .helpers import REPO

    body = json.loads((REPO / "examples" / "warehouse_one_way.json").read_text())
    job_id = jobs_client.post("/jobs", json=body).json()["id"]
    job = wait_for(jobs_client, job_id, finished)
    direct = jobs_client.post("/allocate", json=body).json()
    assert job["status"] == "succeeded"
    assert job["result"]["routes"] == direct["routes"]
    assert job["result"]["summary"] == direct["summary"]
