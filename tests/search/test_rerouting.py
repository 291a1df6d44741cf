"""Rerouter: LKH calls are planned against the deadline, cached, and only ever shorten routes."""

import time

import numpy as np

from service.core import Objective, Solution, random_problem
from service.routing import LKHSolver, closed_form_order
from service.search.rerouting import Rerouter
from service.search.state import Geometry, SearchState


class ReversingSolver:
    """Returns the reversed order (same length) and counts the stops it was asked about."""

    name = "reversing"

    def __init__(self):
        self.stops_seen = []

    def order(self, depot, stops):
        self.stops_seen.append(len(stops))
        tiny = closed_form_order(depot, stops)
        return tiny if tiny is not None else np.arange(len(stops))[::-1]

    def order_many(self, tours):
        return [self.order(depot, stops) for depot, stops in tours]


def scrambled_state(n=40, m=3, seed=0):
    rng = np.random.default_rng(seed)
    problem = random_problem(rng, n, m)
    solution = Solution.from_assignment_order(rng.integers(0, m, n), m)
    return problem, SearchState(Geometry(problem), Objective(), solution)


def test_reroute_shortens_scrambled_routes_and_caches_them():
    """LKH shortens each scrambled route; a second request is served from the cache."""
    problem, state = scrambled_state()
    rerouter = Rerouter(problem, LKHSolver())
    before = state.durations.copy()
    changed = rerouter.reroute(state, [0, 1, 2], time.perf_counter() + 30)
    assert sorted(changed) == [0, 1, 2]
    assert (state.durations < before - 1e-9).all()
    calls = rerouter.calls
    assert all(rerouter.known(r, state.sequences[r]) for r in range(3))
    assert rerouter.reroute(state, [0, 1, 2], time.perf_counter() + 30) == []
    assert rerouter.calls == calls


def test_no_call_is_made_when_the_prediction_does_not_fit_the_deadline():
    """With the deadline already near, the solver is not called at all."""
    problem, state = scrambled_state(n=300, m=1)
    solver = ReversingSolver()
    rerouter = Rerouter(problem, solver)
    assert rerouter.reroute(state, [0], time.perf_counter() + 0.001) == []
    assert solver.stops_seen == []


def test_an_order_that_is_not_shorter_is_not_taken():
    """A tour solver answer no shorter than the current route leaves the route unchanged."""
    problem, state = scrambled_state(n=20, m=2, seed=3)
    solver = ReversingSolver()
    rerouter = Rerouter(problem, solver)
    sequences = [seq.copy() for seq in state.sequences]
    assert rerouter.reroute(state, [0, 1], time.perf_counter() + 30) == []
    assert all(np.array_equal(a, b) for a, b in zip(sequences, state.sequences))
    assert len(solver.stops_seen) == 2


def test_rate_learns_from_slow_calls_at_once():
    """A call slower than predicted raises the prediction immediately (never too low)."""
    problem, _ = scrambled_state()
    rerouter = Rerouter(problem, LKHSolver())
    before = rerouter.predict(100)
    rerouter.learn(elapsed=1.0, stops=100)
    assert rerouter.predict(100) >= 0.99
    assert rerouter.predict(100) > before
    rerouter.learn(elapsed=0.0, stops=8)  # tiny tours do not teach the rate
    assert rerouter.predict(100) >= 0.99
