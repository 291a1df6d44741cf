"""A native solver crash or hang, injected through the service, costs only that request."""

from __future__ import annotations

import os
import time

import pytest

from service.factory import build_solver
from service.policy.checkpoint import load_policy
from service.routing.faults import DEFAULT_TRIGGER, FaultyTourSolver
from service.routing.isolated import IsolatedTourSolver

from .helpers import allocate_body, assert_problem, assert_valid_answer

#: How long past the solver's timeout a hung call may take to fail: generous, so only a call
#: that is not cut off fails (a hang lasts 60 s).
GRACE_S = 30.0


def faulty_loader(mode: str, timeout_s: float = 30.0):
    """The real policy, with LKH isolated in a child that fails on a depot at the trigger."""
    solvers = []

    def load(settings):
        tour_solver = IsolatedTourSolver(FaultyTourSolver(mode, hang_s=60), timeout_s=timeout_s)
        tour_solver.warm_up()
        solvers.append(tour_solver)
        policy = load_policy(settings.model_path)
        return build_solver(policy, tour_solver=tour_solver, refine=True)

    return load, solvers


def trigger_body():
    body = allocate_body(num_tasks=10, num_robots=2, seed=3, multi_depot=True)
    body["robots"][1]["depot"] = list(DEFAULT_TRIGGER)
    return body


@pytest.mark.parametrize(
    # the hang's timeout (3 s) also bounds every healthy call after it, which a loaded machine
    # makes some ten times slower than the few ms they take
    ("mode", "timeout_s"),
    [("segfault", 30.0), ("abort", 30.0), ("hang", 3.0)],
)
def test_a_crashing_native_solver_costs_one_request(make_client, mode, timeout_s):
    """The crashing (or hanging) call is a problem+json 500 routing_failed; the service, the
    readiness probe and the next requests carry on with a fresh solver process."""
    loader, solvers = faulty_loader(mode, timeout_s)
    with make_client(loader, readiness_ttl_s=0) as client:
        (tour_solver,) = solvers
        before = tour_solver.worker_pids
        started = time.perf_counter()
        response = client.post("/allocate", json=trigger_body(), headers={"X-Request-ID": mode})
        elapsed = time.perf_counter() - started
        problem = assert_problem(response, 500, "routing_failed")
        assert problem["request_id"] == mode
        assert elapsed < timeout_s + GRACE_S
        assert tour_solver.worker_pids != before  # the broken child was replaced
        assert all(pid != os.getpid() for pid in tour_solver.worker_pids)
        for seed in range(3):
            body = allocate_body(num_tasks=30, num_robots=3, seed=seed)
            ok = client.post("/allocate", json=body)
            assert ok.status_code == 200
            assert_valid_answer(body, ok.json())
        assert client.get("/readyz").status_code == 200
        assert 'gnpn_errors_total{code="routing_failed"} 1.0' in client.get("/metrics").text
