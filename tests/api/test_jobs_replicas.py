"""Two real ``gnpn serve`` replicas over one real PostgreSQL: a job runs on exactly one, a
cancel reaches the replica that runs it, a killed replica's job is finished by the other."""

from __future__ import annotations

import time

import httpx

from tests.jobs.postgres import postgres, postgres_url  # noqa: F401 (fixtures)

from .helpers import assert_problem, assert_valid_answer, running_server
from .test_jobs_server import long_body, short_body, submit, wait_until

#: Generous: only catches a takeover that never happens. How soon a replica takes over is
#: the lease (``job_lease_s``) plus a poll, which the deployment's settings state; a
#: test's verdict does not depend on it.
TAKEOVER_HANG_S = 180


def replica_settings(url: str) -> dict:
    return {
        "job_store": url,
        "job_workers": 1,
        # Long enough that a loaded machine never misses a lease's worth of heartbeats
        # (the job would run on both replicas), short enough for a quick takeover.
        "job_lease_s": 10.0,
        "job_heartbeat_s": 0.3,
        "job_poll_s": 0.3,
        "solve_concurrency": 1,
    }


def runner_of(job_id: str, servers) -> list:
    """The replicas whose log says they started the job (one line per attempt)."""
    return [
        server
        for server in servers
        for line in server.log_lines()
        if line.get("message") == "job started" and line.get("job_id") == job_id
    ]


def logged_runner_of(job_id: str, servers, attempts: int = 1) -> list:
    """``runner_of`` once ``attempts`` starts are logged: a replica logs "job started" just
    after its claim is stored, so a GET may show the job running a moment before the line."""
    deadline = time.monotonic() + TAKEOVER_HANG_S  # only catches a line that never comes
    while len(found := runner_of(job_id, servers)) < attempts:
        assert time.monotonic() < deadline, f"no 'job started' line for {job_id}"
        time.sleep(0.1)
    return found


def test_replicas_share_jobs_through_postgres(model_dir, tmp_path, postgres, postgres_url):  # noqa: F811
    """Each job starts on exactly one replica; GET and DELETE work on either (the cancel
    reaches the runner through the store); SIGKILL the runner and the other replica runs the
    job again once its lease expired; a store that goes away is 503 store_unavailable and not ready,
    and the replicas recover when it is back."""
    settings = replica_settings(postgres_url)
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
    with (
        running_server(model_dir, tmp_path / "a", **settings) as a,
        running_server(model_dir, tmp_path / "b", **settings) as b,
    ):
        servers = [a, b]
        first = submit(a.url, long_body(1))
        wait_until(a.url, first, lambda j: j["status"] == "running")
        second = submit(a.url, long_body(2))
        wait_until(b.url, second, lambda j: j["status"] == "running")
        (runs_first,) = logged_runner_of(first, servers)
        (runs_second,) = logged_runner_of(second, servers)
        assert runs_first is not runs_second  # one worker each: the second went elsewhere
        other = a if runs_second is b else b
        httpx.delete(f"{other.url}/jobs/{second}", timeout=30)
        cancelled = wait_until(runs_second.url, second, lambda j: j["status"] == "cancelled")
        assert_valid_answer(long_body(2), cancelled["result"])

        runs_first.process.kill()
        runs_first.process.wait(30)
        survivor = a if runs_first is b else b
        taken = wait_until(
            survivor.url,
            first,
            lambda j: j["status"] == "running" and j["attempts"] == 2,
            timeout=TAKEOVER_HANG_S,
        )
        assert taken["attempts"] == 2
        assert logged_runner_of(first, [survivor]) == [survivor]
        httpx.delete(f"{survivor.url}/jobs/{first}", timeout=30)
        wait_until(survivor.url, first, lambda j: j["status"] == "cancelled")

        short = submit(survivor.url, short_body(3))
        done = wait_until(survivor.url, short, lambda j: j["status"] == "succeeded")
        assert done["attempts"] == 1
        assert_valid_answer(short_body(3), done["result"])

        postgres.stop()
        try:
            down = httpx.post(f"{survivor.url}/jobs", json=short_body(4), timeout=30)
            assert_problem(down, 503, "store_unavailable")
            assert_problem(httpx.get(f"{survivor.url}/readyz", timeout=30), 503, "not_ready")
        finally:
            postgres.start()
        deadline = time.monotonic() + 120  # only catches a hang
        while httpx.get(f"{survivor.url}/readyz", timeout=30).status_code != 200:
            assert time.monotonic() < deadline, "not ready again after the store came back"
            time.sleep(0.2)
        listed = httpx.get(f"{survivor.url}/jobs", timeout=30).json()["jobs"]
        assert {j["id"] for j in listed} == {first, second, short}  # nothing half written
