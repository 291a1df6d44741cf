"""Exchanges between the longest route and the others: exact durations, cheapest positions,
feasible plans, and accepted exchanges in the descent that the core evaluates alike."""

import numpy as np
import pytest

from service.core import Objective, Problem, Solution, TravelCosts, random_problem
from service.core.constraints import Constraints
from service.core.errors import InvalidParameterError
from service.core.feasibility import violations
from service.search.local_search import LocalSearch
from service.search.moves import EXCHANGE, Candidates, apply_candidate, longest_exchanges
from service.search.params import SearchParams
from service.search.repair import construct
from service.search.state import Geometry, SearchState


def fleet_problem(rng, n, m, *, limits):
    """Single-depot fleet with other ends, open tours, speeds, service times and skills."""
    depots = np.repeat(rng.random((1, 2)), m, axis=0)
    ends = np.where(rng.random((m, 1)) < 0.5, rng.random((m, 2)), depots)
    rules = Constraints(
        m,
        n,
        speed=rng.uniform(0.5, 2.0, m),
        service_time=rng.uniform(0.0, 0.1, n),
        max_distance=rng.uniform(2.0, 5.0, m) if limits else None,
        max_duration=rng.uniform(3.0, 8.0, m) if limits else None,
        robot_skills=rng.random((m, 2)) < 0.7,
        task_skills=rng.random((n, 2)) < 0.15,
    )
    return Problem(
        depots, rng.random((n, 2)), ends=ends, open_tour=rng.random(m) < 0.3, constraints=rules
    )


def moved(state, moves, index):
    """The solution after candidate ``index`` (before any clean-up) and its two routes."""
    route_a, seq_a, spots_a, route_b, seq_b, spots_b = apply_candidate(state, moves, index)
    routes = [tuple(int(t) for t in seq) for seq in state.sequences]
    routes[route_a] = tuple(int(t) for t in seq_a)
    routes[route_b] = tuple(int(t) for t in seq_b)
    return route_a, route_b, Solution(tuple(routes))


def check_exact(problem, state, moves):
    """Every candidate's claimed durations are the core's durations of its two new routes."""
    n = problem.num_tasks
    for index in range(len(moves)):
        route_a, route_b, solution = moved(state, moves, index)
        assert (route_a, route_b) == (moves.route_a[index], moves.route_b[index])
        durations = solution.durations(problem)
        assert durations[route_a] == pytest.approx(moves.new_a[index], rel=1e-12, abs=1e-12)
        assert durations[route_b] == pytest.approx(moves.new_b[index], rel=1e-12, abs=1e-12)
        routed = sorted(t for route in solution.routes for t in route)
        assert routed == np.flatnonzero(state.route_of[:n] >= 0).tolist()
        assert not violations(problem, solution)


def plain_states(rng, count, sizes=(6, 40)):
    for _ in range(count):
        n, m = int(rng.integers(*sizes)), int(rng.integers(2, 6))
        problem = random_problem(rng, n, m, str(rng.choice(["single", "multi"])))
        solution = Solution.from_assignment_order(rng.integers(0, m, n), m)
        yield problem, SearchState(Geometry(problem), Objective(0.9), solution)


def test_exchange_durations_are_the_core_evaluation_of_the_new_routes():
    """Plain single- and multi-depot problems: claimed durations equal the core's."""
    rng = np.random.default_rng(3)
    seen = 0
    for problem, state in plain_states(rng, 12):
        longest = int(np.argmax(state.durations))
        moves = longest_exchanges(state, longest, state.geometry.task_neighbours(5))
        assert (moves.kind == EXCHANGE).all() and (moves.route_a == longest).all()
        check_exact(problem, state, moves)
        seen += len(moves)
    assert seen > 100


@pytest.mark.parametrize("limits", [False, True])
def test_exchanges_on_fleets_are_exact_and_keep_limits_and_skills(limits):
    """Speeds, service times, other ends, open tours, skills and limits: exact and feasible."""
    rng = np.random.default_rng(7)
    seen = 0
    for _ in range(8):
        problem = fleet_problem(rng, 30, 4, limits=limits)
        geometry = Geometry(problem)
        state = SearchState(geometry, Objective(0.9), construct(problem, Objective(0.9), geometry))
        longest = int(np.argmax(state.durations))
        moves = longest_exchanges(state, longest, geometry.task_neighbours(6))
        check_exact(problem, state, moves)
        seen += len(moves)
    assert seen > 50


def test_exchanges_on_asymmetric_matrices_are_exact():
    """Travel-cost matrices that differ each way: every cost taken in the direction of travel."""
    rng = np.random.default_rng(9)
    seen = 0
    for _ in range(6):
        n, m = 25, 3
        matrix = rng.random((n + m, n + m)) * 10
        problem = Problem(
            rng.random((m, 2)), rng.random((n, 2)), TravelCosts(matrix, np.arange(n + m))
        )
        geometry = Geometry(problem)
        solution = Solution.from_assignment_order(rng.integers(0, m, n), m)
        state = SearchState(geometry, Objective(0.9), solution)
        longest = int(np.argmax(state.durations))
        moves = longest_exchanges(state, longest, geometry.task_neighbours(5))
        check_exact(problem, state, moves)
        seen += len(moves)
    assert seen > 50


def test_each_task_goes_to_its_cheapest_position_in_the_other_route():
    """Brute force over every position: both inserted tasks land where they cost least."""
    rng = np.random.default_rng(5)
    for problem, state in plain_states(rng, 6):
        longest = int(np.argmax(state.durations))
        moves = longest_exchanges(state, longest, state.geometry.task_neighbours(4))
        for index in range(len(moves)):
            i, j = int(moves.first[index]), int(moves.anchor[index])
            a, b = longest, int(moves.route_b[index])
            best = []
            for route, leaving, arriving in ((a, i, j), (b, j, i)):
                rest = [t for t in state.sequences[route].tolist() if t != leaving]
                lengths = []
                for k in range(len(rest) + 1):
                    routes = [tuple(int(t) for t in s) for s in state.sequences]
                    routes[route] = tuple(rest[:k] + [arriving] + rest[k:])
                    lengths.append(Solution(tuple(routes)).durations(problem)[route])
                best.append(min(lengths))
            assert moves.new_a[index] == pytest.approx(best[0], abs=1e-12)
            assert moves.new_b[index] == pytest.approx(best[1], abs=1e-12)


class CheckedSearch(LocalSearch):
    """A descent that checks each exchange it applies against the core before applying it."""

    def __init__(self, problem, *args):
        super().__init__(*args)
        self.problem = problem
        self.exchanges_applied = 0

    def apply(self, state, moves: Candidates, index: int, deadline: float) -> None:
        if moves.kind[index] == EXCHANGE:
            route_a, route_b, solution = moved(state, moves, index)
            durations = solution.durations(self.problem)
            assert durations[route_a] == pytest.approx(moves.new_a[index], rel=1e-12)
            assert durations[route_b] == pytest.approx(moves.new_b[index], rel=1e-12)
            # improving: a lower objective (the makespan, or the mean where it falls more)
            assert state.objective(durations) <= state.value() + 1e-12
            self.exchanges_applied += 1
        super().apply(state, moves, index, deadline)


def test_accepted_exchanges_in_the_descent_are_exact():
    """With the flag on the descent applies exchanges, each as the core evaluates it (they
    are scored where no cheaper move helps: rare, hence the larger instances)."""
    rng = np.random.default_rng(1)
    applied = 0
    for problem, state in plain_states(rng, 8, sizes=(100, 200)):
        geometry = state.geometry
        search = CheckedSearch(problem, geometry, geometry.task_neighbours(6), rng)
        search.exchanges = True
        search.descend(state, None, deadline=float("inf"))
        applied += search.exchanges_applied
        solution = state.to_solution()
        np.testing.assert_allclose(state.durations, solution.durations(problem), rtol=1e-12)
    assert applied > 0


def test_the_flag_is_a_boolean():
    """``longest_exchanges`` accepts true / false only."""
    assert SearchParams(longest_exchanges=True).longest_exchanges
    with pytest.raises(InvalidParameterError):
        SearchParams(longest_exchanges=1)  # type: ignore[arg-type]
