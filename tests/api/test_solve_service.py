"""Model loading, readiness, bounded concurrency and the time budget of the serving engine."""

from __future__ import annotations

import logging
import shutil
import threading
import time

import pytest

from service.core.errors import RoutingError
from service.routing.lkh import LKHSolver

from .helpers import allocate_body, assert_problem, assert_valid_answer, heuristic_loader

#: Waits that only catch a hang (a gate, a thread, a state to be reached): a loaded machine is
#: slower and must still pass.
HANG_S = 120.0


def _until(condition) -> bool:
    """Polls ``condition`` until it holds (or a hang is caught)."""
    deadline = time.monotonic() + HANG_S
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.02)
    return condition()


def _broken_copy(model_dir, tmp_path, damage):
    target = tmp_path / "model"
    shutil.copytree(model_dir, target)
    damage(target)
    return target


def _truncate(directory):
    weights = directory / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[: weights.stat().st_size // 2])


def _tamper(directory):
    weights = directory / "model.safetensors"
    data = bytearray(weights.read_bytes())
    data[-5] ^= 0x01  # one bit of one weight
    weights.write_bytes(bytes(data))


def _remove(directory):
    shutil.rmtree(directory)


@pytest.mark.parametrize(
    ("damage", "reason"),
    [(_remove, "no model card"), (_truncate, "sha256"), (_tamper, "sha256")],
    ids=["missing", "truncated", "tampered"],
)
def test_a_bad_checkpoint_keeps_the_service_unready(
    make_client, model_dir, tmp_path, caplog, damage, reason
):
    """Missing, truncated or tampered weights: /readyz 503 with the reason, logged; /allocate
    503; /healthz still up (the process does not crash-loop)."""
    broken = _broken_copy(model_dir, tmp_path, damage)
    with caplog.at_level(logging.ERROR, logger="gnpn.api"), make_client(model_path=broken) as c:
        problem = assert_problem(c.get("/readyz"), 503, "not_ready")
        assert reason in problem["detail"] and "model not loaded" in problem["detail"]
        response = c.post("/allocate", json=allocate_body())
        problem = assert_problem(response, 503, "model_unavailable")
        assert reason in problem["detail"]
        assert_problem(c.get("/models"), 503, "model_unavailable")
        assert c.get("/healthz").status_code == 200
        assert "gnpn_ready 0.0" in c.get("/metrics").text
    logged = [r for r in caplog.records if r.getMessage().startswith("model not loaded")]
    assert len(logged) == 1 and reason in logged[0].fields["reason"]


class FailingAfterStart:
    """LKH until ``broken`` is set, then a routing failure (as a crashed child would give)."""

    name = "lkh"

    def __init__(self):
        self.broken = False
        self.inner = LKHSolver()

    def order(self, depot, stops):
        return self.order_many([(depot, stops)])[0]

    def order_many(self, tours):
        if self.broken:
            raise RoutingError("LKH child process died (SIGSEGV)")
        return self.inner.order_many(tours)


def test_readiness_follows_the_solver(make_client):
    """/readyz re-runs its tiny real allocation: a solver that breaks makes it 503."""
    solver = FailingAfterStart()
    with make_client(heuristic_loader(tour_solver=solver), readiness_ttl_s=0) as c:
        assert c.get("/readyz").status_code == 200
        # /readyz waits for the probe it starts at most READINESS_WAIT_S, then answers the last
        # known state: on a loaded machine the new state may show one call later.
        solver.broken = True
        assert _until(lambda: c.get("/readyz").status_code == 503)
        problem = assert_problem(c.get("/readyz"), 503, "not_ready")
        assert "RoutingError" in problem["detail"]
        solver.broken = False
        assert _until(lambda: c.get("/readyz").status_code == 200)


def test_a_routing_failure_costs_one_request(make_client):
    """RoutingError is a problem+json 500 routing_failed; the next request is served."""
    solver = FailingAfterStart()
    body = allocate_body(num_tasks=30, num_robots=2)
    with make_client(heuristic_loader(tour_solver=solver)) as c:
        solver.broken = True
        problem = assert_problem(c.post("/allocate", json=body), 500, "routing_failed")
        assert "SIGSEGV" not in problem["detail"]
        solver.broken = False
        assert c.post("/allocate", json=body).status_code == 200


def _gate():
    """An allocator hook that blocks solves of 9-task problems until released."""
    entered, release = threading.Event(), threading.Event()

    def before_propose(problem):
        if problem.num_tasks == 9:
            entered.set()
            assert release.wait(HANG_S)

    return before_propose, entered, release


def test_a_burst_beyond_the_queue_is_refused_with_503(make_client):
    """With every solver busy and the queue full, a request is refused at once (overloaded,
    Retry-After) instead of piling up; the running one still finishes."""
    before_propose, entered, release = _gate()
    loader = heuristic_loader(before_propose)
    with make_client(loader, solve_concurrency=1, max_queued_requests=0) as c:
        results = {}
        blocked = threading.Thread(
            target=lambda: results.update(first=c.post("/allocate", json=allocate_body(9, 2)))
        )
        blocked.start()
        assert entered.wait(HANG_S)
        assert "gnpn_solves_admitted 1.0" in c.get("/metrics").text
        refused = c.post("/allocate", json=allocate_body(5, 2))
        # "At once": the refusal came while the first solve is still held at the gate, so it
        # did not wait for a solver (a queued request would have had to wait for the release).
        assert "first" not in results and blocked.is_alive()
        problem = assert_problem(refused, 503, "overloaded")
        assert refused.headers["retry-after"] == "1" and "limit 1" in problem["detail"]
        assert c.get("/healthz").status_code == 200  # the event loop is free meanwhile
        release.set()
        blocked.join(HANG_S)
        assert results["first"].status_code == 200


def test_queued_time_counts_against_the_time_limit(make_client):
    """A request that waited for a solver gets its time limit minus the wait, and says so."""
    before_propose, entered, release = _gate()
    seen_limits = []

    def loader(settings):
        solver = heuristic_loader(before_propose)(settings)
        inner_solve = solver.solve

        def solve(problem, options):
            seen_limits.append(options.time_limit_ms)
            return inner_solve(problem, options)

        solver.solve = solve
        return solver

    with make_client(loader, solve_concurrency=1) as c:
        seen_limits.clear()  # the readiness probe's solve
        first = threading.Thread(target=lambda: c.post("/allocate", json=allocate_body(9, 2)))
        first.start()
        assert entered.wait(HANG_S)
        results = {}
        second = threading.Thread(
            target=lambda: results.update(
                r=c.post("/allocate", json=allocate_body(12, 2, time_limit_ms=1000))
            )
        )
        second.start()
        # the second request is admitted (waiting for the solver) before its wait is timed
        assert _until(lambda: "gnpn_solves_admitted 2.0" in c.get("/metrics").text)
        time.sleep(0.3)  # at least this long in the queue; a slow machine only adds to it
        release.set()
        first.join(HANG_S)
        second.join(HANG_S)
        answer = results["r"].json()
        assert answer["computing_times"]["queue_ms"] >= 250
        assert seen_limits[0] == 0  # the fast-path request
        assert seen_limits[1] <= 1000 - 250 and seen_limits[1] >= 1


def test_the_model_loads_once(make_client):
    """The loader runs once per app, in the lifespan, however many requests follow."""
    calls = []

    def loader(settings):
        calls.append(settings.model_path)
        return heuristic_loader()(settings)

    with make_client(loader) as c:
        for _ in range(3):
            assert c.post("/allocate", json=allocate_body()).status_code == 200
    assert len(calls) == 1


def test_the_default_pipeline_isolates_routing(make_client):
    """With isolate_routing (the default) LKH runs in child processes, one per concurrent solve,
    and they are stopped when the app shuts down."""
    with make_client(isolate_routing=True, solve_concurrency=2) as client:
        tour_solver = client.app.state.solve_service._solver.tour_solver
        assert type(tour_solver).__name__ == "IsolatedTourSolver"
        assert len(tour_solver.worker_pids) == 2
        assert client.post("/allocate", json=allocate_body(30, 2)).status_code == 200
        children = list(tour_solver._workers)
    assert all(worker.process is None for worker in children)


class OneBusyWorker:
    """LKH behind one lock, like a single isolated worker; a tour of ``slow_stops`` stops holds
    it until ``release`` is set (a long request)."""

    name = "lkh"

    def __init__(self, slow_stops):
        self.lock = threading.Lock()
        self.inner = LKHSolver()
        self.slow_stops = slow_stops
        self.busy, self.release = threading.Event(), threading.Event()

    def order(self, depot, stops):
        return self.order_many([(depot, stops)])[0]

    def order_many(self, tours):
        with self.lock:
            if sum(len(stops) for _, stops in tours) == self.slow_stops:
                self.busy.set()
                assert self.release.wait(HANG_S)
            return self.inner.order_many(tours)


def test_readyz_answers_while_every_solve_slot_is_busy(make_client):
    """With both solve slots held by long requests that occupy the LKH worker, /readyz still
    answers with the last known state (its probe runs in the background): it answers while
    the worker is still held, so it did not wait for it."""
    solver = OneBusyWorker(slow_stops=30)
    loader = heuristic_loader(tour_solver=solver)
    with make_client(loader, solve_concurrency=2, readiness_ttl_s=0) as c:
        threads = [
            threading.Thread(target=lambda: c.post("/allocate", json=allocate_body(30, 1)))
            for _ in range(2)
        ]
        for thread in threads:
            thread.start()
        assert solver.busy.wait(HANG_S)  # the worker is busy with a long request
        assert _until(lambda: "gnpn_solves_admitted 2.0" in c.get("/metrics").text)
        for _ in range(3):
            response = c.get("/readyz")
            assert response.status_code == 200 and response.json()["status"] == "ready"
            assert not solver.release.is_set() and all(t.is_alive() for t in threads)
        solver.release.set()
        for thread in threads:
            thread.join(HANG_S)
        assert not any(t.is_alive() for t in threads)


class FailsInsideTheSearch:
    """LKH for whole allocations (two robots: two tours); a single-tour call, as the search's
    re-routing makes, fails like a crashed worker once ``broken`` is set."""

    name = "lkh"

    def __init__(self):
        self.broken = False
        self.failed = 0
        self.inner = LKHSolver()

    def order(self, depot, stops):
        return self.order_many([(depot, stops)])[0]

    def order_many(self, tours):
        if self.broken and len(tours) == 1:
            self.failed += 1
            raise RoutingError("LKH child process died (SIGSEGV)")
        return self.inner.order_many(tours)


def test_a_routing_failure_inside_the_search_returns_the_best_valid_answer(make_client):
    """A RoutingError during refinement is contained: 200 with a valid answer no worse than the
    fast path, and gnpn_search_routing_failures_total counts it."""
    solver = FailsInsideTheSearch()
    fast = allocate_body(num_tasks=60, num_robots=2, seed=4)
    # a time limit never reached: the failure happens in the search on any machine
    refined = allocate_body(num_tasks=60, num_robots=2, seed=4, time_limit_ms=300_000)
    refined["options"]["max_iterations"] = 200
    with make_client(heuristic_loader(tour_solver=solver), max_time_limit_ms=300_000) as c:
        baseline = c.post("/allocate", json=fast).json()["summary"]["objective"]
        solver.broken = True
        response = c.post("/allocate", json=refined)
        assert response.status_code == 200, response.text
        answer = response.json()
        assert_valid_answer(refined, answer)
        assert answer["summary"]["objective"] <= baseline + 1e-12
        assert solver.failed == 1  # one failure, then no further solver calls in that run
        assert "gnpn_search_routing_failures_total 1.0" in c.get("/metrics").text
