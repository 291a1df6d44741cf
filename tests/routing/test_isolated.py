"""IsolatedTourSolver: a crash or hang of the native solver costs one call, never the process."""

import functools
import threading
import time

import numpy as np
import pytest

from service.core import InvalidParameterError, Problem, RoutingError
from service.routing.faults import DEFAULT_TRIGGER, FaultyTourSolver
from service.routing.isolated import IsolatedTourSolver, pack_tours, unpack_tours
from service.routing.lkh import LKHSolver
from service.routing.protocol import route_assignment

#: The hung call's timeout, which also bounds the healthy calls after it (a 60-stop tour
#: takes some 10-30 ms, a loaded machine ten times that): only a hang reaches it.
TIMEOUT_S = 3.0
#: How long past ``TIMEOUT_S`` the hung call may take to fail (kill, restart): generous, so
#: only a call that is not cut off fails (the child hangs for an hour).
GRACE_S = 30.0


def _tours(seed, sizes=(0, 1, 3, 9, 25, 60)):
    rng = np.random.default_rng(seed)
    return [(rng.random(2), rng.random((k, 2))) for k in sizes]


def _assert_same_orders(got, want):
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)


CRASHING_TOUR = (np.array(DEFAULT_TRIGGER), np.random.default_rng(0).random((12, 2)))


@pytest.fixture(scope="module")
def segfaulting():
    """Two workers whose solver segfaults on the trigger depot (restarts are part of the test)."""
    solver = IsolatedTourSolver(
        functools.partial(FaultyTourSolver, mode="segfault"), timeout_s=10.0, workers=2
    )
    solver.warm_up()
    yield solver
    solver.close()


def test_results_equal_the_in_process_solver(segfaulting):
    """The same tours, the same orders as LKHSolver in this process."""
    for seed in range(3):
        tours = _tours(seed)
        _assert_same_orders(segfaulting.order_many(tours), LKHSolver().order_many(tours))
    depot, stops = _tours(9)[-1]
    np.testing.assert_array_equal(segfaulting.order(depot, stops), LKHSolver().order(depot, stops))


def test_route_assignment_through_the_isolated_solver(segfaulting):
    """A whole allocation routed out of process gives the in-process solution."""
    rng = np.random.default_rng(4)
    problem = Problem(rng.random((4, 2)), rng.random((40, 2)))
    assignment = rng.integers(0, 4, size=40)
    isolated = route_assignment(problem, assignment, segfaulting)
    assert isolated == route_assignment(problem, assignment, LKHSolver())


def test_segfault_fails_only_that_call(segfaulting):
    """A segfault in the child: RoutingError for that call, the next call is served."""
    tours = _tours(5)
    expected = LKHSolver().order_many(tours)
    before = set(segfaulting.worker_pids)
    with pytest.raises(RoutingError, match="crashed .*signal 11"):
        segfaulting.order_many(tours[:2] + [CRASHING_TOUR])
    assert set(segfaulting.worker_pids) != before  # the dead worker was replaced
    _assert_same_orders(segfaulting.order_many(tours), expected)
    # And again: every crash is survived, not only the first.
    with pytest.raises(RoutingError):
        segfaulting.order_many([CRASHING_TOUR])
    _assert_same_orders(segfaulting.order_many(tours), expected)


def test_abort_fails_only_that_call():
    """SIGABRT (a failed C assertion) in the child: RoutingError, then normal service."""
    with IsolatedTourSolver(
        functools.partial(FaultyTourSolver, mode="abort"), timeout_s=10.0
    ) as solver:
        with pytest.raises(RoutingError, match="signal 6"):
            solver.order_many([CRASHING_TOUR])
        tours = _tours(6)
        _assert_same_orders(solver.order_many(tours), LKHSolver().order_many(tours))


def test_hang_is_killed_after_the_timeout():
    """A child that never answers: RoutingError after timeout_s, then normal service."""
    with IsolatedTourSolver(
        functools.partial(FaultyTourSolver, mode="hang"), timeout_s=TIMEOUT_S
    ) as solver:
        solver.warm_up()
        hung_pid = solver.worker_pids[0]
        start = time.perf_counter()
        with pytest.raises(RoutingError, match="time limit"):
            solver.order_many([CRASHING_TOUR])
        elapsed = time.perf_counter() - start
        assert TIMEOUT_S <= elapsed < TIMEOUT_S + GRACE_S
        assert hung_pid not in solver.worker_pids
        tours = _tours(7)
        _assert_same_orders(solver.order_many(tours), LKHSolver().order_many(tours))


class _Raises:
    name = "raises"

    def order_many(self, tours):
        raise ValueError("no tour for you")


def test_python_error_in_the_solver_keeps_the_worker():
    """An ordinary exception in the inner solver is a RoutingError; the worker lives on."""
    with IsolatedTourSolver(_Raises(), timeout_s=10.0) as solver:
        with pytest.raises(RoutingError, match="ValueError: no tour for you"):
            solver.order_many(_tours(1))
        pid = solver.worker_pids
        with pytest.raises(RoutingError):
            solver.order_many(_tours(2))
        assert solver.worker_pids == pid


class _CannotBuild:
    def __call__(self):
        raise RuntimeError("no native library")


def test_a_solver_that_cannot_be_built_is_a_routing_error():
    """A factory failing in the child is reported, not hung on."""
    with IsolatedTourSolver(_CannotBuild(), timeout_s=10.0) as solver:
        with pytest.raises(RoutingError, match="could not be built"):
            solver.order_many(_tours(1))


def test_concurrent_requests_get_their_own_answers(segfaulting):
    """Threads sharing the pool each get exactly the serial answer for their tours."""
    jobs = [_tours(seed, sizes=(4, 8, 30)) for seed in range(8)]
    expected = [LKHSolver().order_many(tours) for tours in jobs]
    results = [None] * len(jobs)

    def work(index):
        results[index] = segfaulting.order_many(jobs[index])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(jobs))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for got, want in zip(results, expected, strict=True):
        _assert_same_orders(got, want)
    assert len(segfaulting.worker_pids) == 2


def test_a_configured_solver_instance_is_used_as_is():
    """Passing an LKHSolver instance runs exactly that configuration in the child."""
    configured = LKHSolver(max_trials=3, initial_period=3, seed=99)
    tours = _tours(10, sizes=(40, 80))
    with IsolatedTourSolver(configured, timeout_s=10.0) as solver:
        _assert_same_orders(solver.order_many(tours), configured.order_many(tours))


def test_closed_solver_refuses_work():
    """After close() the workers are gone and a call is a RoutingError."""
    solver = IsolatedTourSolver(LKHSolver, timeout_s=10.0)
    assert [len(o) for o in solver.order_many(_tours(3, sizes=(5,)))] == [5]
    pids = solver.worker_pids
    solver.close()
    assert solver.worker_pids == [] and pids
    with pytest.raises(RoutingError, match="closed"):
        solver.order_many(_tours(3))


def test_messages_round_trip():
    """pack_tours / unpack_tours keep every depot and stop, empty tours and lists included."""
    tours = _tours(8, sizes=(0, 2, 7))
    unpacked = unpack_tours(pack_tours(tours))
    assert len(unpacked) == 3
    for (depot, stops), (got_depot, got_stops) in zip(tours, unpacked, strict=True):
        np.testing.assert_array_equal(got_depot, depot)
        np.testing.assert_array_equal(got_stops, stops.reshape(-1, 2))
    assert unpack_tours(pack_tours([])) == []


@pytest.mark.parametrize(
    "arguments", [{"timeout_s": 0}, {"timeout_s": -1.0}, {"workers": 0}, {"start_method": "x"}]
)
def test_invalid_settings_are_rejected(arguments):
    """Timeout and pool size must be positive, the start method must exist."""
    with pytest.raises(InvalidParameterError):
        IsolatedTourSolver(LKHSolver, **{"timeout_s": 1.0, **arguments})


def test_fault_injection_only_fires_on_its_trigger():
    """FaultyTourSolver is plain LKH on every other depot, and checks its mode."""
    faulty = FaultyTourSolver(mode="segfault")
    tours = _tours(11)
    _assert_same_orders(faulty.order_many(tours), LKHSolver().order_many(tours))
    with pytest.raises(ValueError, match="mode"):
        FaultyTourSolver(mode="explode")


def test_a_worker_is_replaced_after_max_calls_with_identical_answers():
    """With max_calls=3 the worker process is replaced after every third call, and every
    answer equals the in-process LKHSolver's."""
    jobs = [_tours(seed) for seed in range(7)]
    expected = [LKHSolver().order_many(tours) for tours in jobs]
    with IsolatedTourSolver(LKHSolver(), timeout_s=10.0, max_calls=3) as solver:
        pids = []
        for tours, want in zip(jobs, expected, strict=True):
            _assert_same_orders(solver.order_many(tours), want)
            pids.append(solver.worker_pids[0])
        assert solver.recycled == 2
    # calls 1-2 on the first process, 3 recycles it (the pid seen after call 3 is the new one)
    assert pids[0] == pids[1] != pids[2] == pids[3] == pids[4] != pids[5] == pids[6]


def test_a_worker_above_the_memory_ceiling_is_replaced():
    """A worker whose resident memory exceeds max_rss_mib is replaced after its call."""
    tours = _tours(1)
    with IsolatedTourSolver(LKHSolver(), timeout_s=10.0, max_calls=None, max_rss_mib=1.0) as s:
        first = s.order_many(tours)
        pid = s.worker_pids[0]
        assert s.recycled == 1
        _assert_same_orders(s.order_many(tours), first)
        assert s.worker_pids[0] != pid
