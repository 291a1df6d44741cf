"""Jobs survive a real ``gnpn serve`` being killed with SIGKILL (SQLite store on disk)."""

from __future__ import annotations

import time

import httpx

from .helpers import allocate_body, assert_problem, assert_valid_answer, running_server

#: Generous: only catches a hang (no verdict depends on speed).
HANG_S = 120
#: Leases short enough that a killed server's jobs are free again soon, long enough that a
#: loaded machine never misses a lease's worth of heartbeats (which would rerun a job that
#: is still running and change its attempt count).
FAST_LEASES = {
    "job_workers": 2,
    "job_lease_s": 10.0,
    "job_heartbeat_s": 0.3,
    "job_poll_s": 0.3,
    "solve_concurrency": 2,
    # /allocate answers a short body too (for comparison): room for its never-reached limit
    "max_time_limit_ms": 300_000,
}


def job(url: str, job_id: str) -> dict:
    response = httpx.get(f"{url}/jobs/{job_id}", timeout=30)
    assert response.status_code == 200, response.text
    return response.json()


def wait_until(url: str, job_id: str, condition, timeout: float = HANG_S) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        found = job(url, job_id)
        if condition(found):
            return found
        assert time.monotonic() < deadline, f"job {job_id} stuck: {found}"
        time.sleep(0.1)


def submit(url: str, body: dict) -> str:
    response = httpx.post(f"{url}/jobs", json=body, timeout=30)
    assert response.status_code == 202, response.text
    return response.json()["id"]


def long_body(seed: int) -> dict:
    """Searches for ten minutes unless stopped."""
    return allocate_body(num_tasks=120, num_robots=4, seed=seed, time_limit_ms=600_000)


def short_body(seed: int) -> dict:
    """A fixed number of iterations (the time limit is never reached): the same answer
    whichever process runs it, however loaded the machine."""
    body = allocate_body(num_tasks=30, num_robots=3, seed=seed, time_limit_ms=300_000)
    body["options"]["max_iterations"] = 30
    return body


def test_jobs_survive_sigkill_and_a_job_that_kills_its_worker_twice_fails(model_dir, tmp_path):
    """SIGKILL with two jobs running and three queued: after a restart every job is there, the
    running ones run again (attempts 2), the queued ones answer exactly what /allocate answers.
    Killed again while running its second attempt, a job ends failed (job_crashed) and the
    server keeps serving."""
    with running_server(model_dir, tmp_path, **FAST_LEASES) as first:
        url = first.url
        doomed, rerun = submit(url, long_body(1)), submit(url, long_body(2))
        shorts = {submit(url, short_body(seed)): short_body(seed) for seed in (3, 4, 5)}
        for job_id in (doomed, rerun):
            wait_until(url, job_id, lambda j: j["status"] == "running")
        assert all(job(url, job_id)["status"] == "queued" for job_id in shorts)
        first.process.kill()
        first.process.wait(30)

    with running_server(model_dir, tmp_path, **FAST_LEASES) as second:
        url = second.url
        for job_id in (doomed, rerun):
            # until its killed lease runs out, the record still shows the first attempt
            # running; then this server claims it again
            again = wait_until(
                url, job_id, lambda j: j["status"] == "running" and j["attempts"] >= 2
            )
            assert again["attempts"] == 2
        # The rerun is cancelled: its best plan so far is its result; the queued ones run.
        httpx.delete(f"{url}/jobs/{rerun}", timeout=30)
        cancelled = wait_until(url, rerun, lambda j: j["status"] == "cancelled")
        assert_valid_answer(long_body(2), cancelled["result"])
        for job_id, body in shorts.items():
            done = wait_until(url, job_id, lambda j: j["status"] == "succeeded")
            assert done["attempts"] == 1
            direct = httpx.post(f"{url}/allocate", json=body, timeout=60).json()
            assert done["result"]["routes"] == direct["routes"]
            assert done["result"]["summary"] == direct["summary"]
        assert job(url, doomed)["status"] == "running"
        second.process.kill()
        second.process.wait(30)

    with running_server(model_dir, tmp_path, **FAST_LEASES) as third:
        url = third.url
        crashed = wait_until(url, doomed, lambda j: j["status"] == "failed")
        assert crashed["attempts"] == 2 and crashed["result"] is None
        assert crashed["error"]["code"] == "job_crashed"
        listed = httpx.get(f"{url}/jobs?limit=10", timeout=30).json()["jobs"]
        assert {j["id"] for j in listed} == {doomed, rerun, *shorts}
        body = short_body(9)
        assert httpx.post(f"{url}/allocate", json=body, timeout=60).status_code == 200
        assert_problem(httpx.get(f"{url}/jobs/unknown", timeout=30), 404, "job_not_found")
