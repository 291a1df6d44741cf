"""Moves on real fleets: exact durations with speeds, service times, other ends and open tours,
and a feasibility filter that drops exactly the moves that break a limit or a skill."""

import numpy as np
import pytest

from service.core import Objective, Problem, Solution, TravelCosts
from service.core.constraints import Constraints
from service.core.feasibility import violations
from service.search.local_search import LocalSearch
from service.search.moves import anywhere_relocations, apply_candidate, neighbourhood
from service.search.repair import construct
from service.search.state import Geometry, SearchState


def fleet_problem(rng, n, m, *, limits=True, skills=True):
    """Random single-depot fleet with chargers, open tours, speeds, service, skills, limits."""
    depots = np.repeat(rng.random((1, 2)), m, axis=0)
    ends = np.where(rng.random((m, 1)) < 0.5, rng.random((m, 2)), depots)
    open_tour = rng.random(m) < 0.3
    robot_skills = rng.random((m, 2)) < 0.6 if skills else None
    task_skills = rng.random((n, 2)) < 0.2 if skills else None
    rules = Constraints(
        m,
        n,
        speed=rng.uniform(0.5, 2.0, m),
        service_time=rng.uniform(0.0, 0.1, n),
        max_distance=rng.uniform(1.5, 4.0, m) if limits else None,
        max_duration=rng.uniform(2.0, 6.0, m) if limits else None,
        robot_skills=robot_skills,
        task_skills=task_skills,
    )
    return Problem(depots, rng.random((n, 2)), ends=ends, open_tour=open_tour, constraints=rules)


def unconstrained_twin(problem):
    """The same geometry, speeds and service times, without limits or skills."""
    rules = problem.constraints
    return problem.with_constraints(
        Constraints(
            problem.num_robots,
            problem.num_tasks,
            speed=rules.speed,
            service_time=rules.service_time,
        )
    )


def moved_solution(state, moves, i):
    route_a, seq_a, _, route_b, seq_b, _ = apply_candidate(state, moves, i)
    routes = [tuple(int(t) for t in seq) for seq in state.sequences]
    routes[route_a] = tuple(int(t) for t in seq_a)
    routes[route_b] = tuple(int(t) for t in seq_b)
    return route_a, route_b, Solution(tuple(routes))


def move_key(moves, i):
    return (moves.kind[i], moves.first[i], moves.last[i], moves.anchor[i], moves.flag[i])


def feasible_keys(problem, state, moves):
    """The moves of ``state`` (solved without the rules) whose result keeps ``problem``'s rules."""
    keys = set()
    for i in range(len(moves)):
        _, _, moved = moved_solution(state, moves, i)
        if not violations(problem, moved):
            keys.add(move_key(moves, i))
    return keys


def twin_searches(problem, twin, rng):
    """States and searches of ``problem`` and its rule-free ``twin`` from one feasible start
    (the insertion construction), sharing neighbour lists so their candidates compare."""
    start = construct(problem, Objective(0.9))
    assert violations(problem, start) == []
    geometry, twin_geometry = Geometry(problem), Geometry(twin)
    neighbours = geometry.task_neighbours(6)
    return (
        SearchState(geometry, Objective(0.9), start),
        LocalSearch(geometry, neighbours, rng),
        SearchState(twin_geometry, Objective(0.9), start),
        LocalSearch(twin_geometry, neighbours, rng),
    )


def all_moves(state, search):
    sources = np.flatnonzero(state.route_of[: state.num_tasks] >= 0)
    x, y = search.pairs.both(sources)
    granular = neighbourhood(state, x, y, sources, search.empty_routes(state))
    return granular, anywhere_relocations(state, sources)


def test_predicted_durations_are_exact_on_fleets_with_ends_speeds_and_service():
    """Every move's predicted durations equal the recomputed ones (chargers, open tours, speeds)."""
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(8):
        problem = fleet_problem(
            rng, int(rng.integers(4, 20)), int(rng.integers(2, 5)), limits=False, skills=False
        )
        m = problem.num_robots
        solution = Solution.from_assignment_order(rng.integers(0, m, problem.num_tasks), m)
        geometry = Geometry(problem)
        state = SearchState(geometry, Objective(0.9), solution)
        assert state.durations == pytest.approx(solution.durations(problem), abs=1e-12)
        search = LocalSearch(geometry, geometry.task_neighbours(6), rng)
        for moves in all_moves(state, search):
            for i in range(len(moves)):
                route_a, route_b, moved = moved_solution(state, moves, i)
                durations = moved.durations(problem)
                assert durations[route_a] == pytest.approx(moves.new_a[i], abs=1e-9)
                assert durations[route_b] == pytest.approx(moves.new_b[i], abs=1e-9)
                checked += 1
    assert checked > 500


def test_the_filter_keeps_exactly_the_feasible_moves():
    """With limits and skills, the candidates are the unconstrained ones that break no rule."""
    rng = np.random.default_rng(8)
    compared = 0
    for _ in range(10):
        problem = fleet_problem(rng, int(rng.integers(6, 18)), int(rng.integers(2, 5)))
        twin = unconstrained_twin(problem)
        m = problem.num_robots
        state, search, twin_state, twin_search = twin_searches(problem, twin, rng)
        geometry = state.geometry
        for moves, twin_moves in zip(all_moves(state, search), all_moves(twin_state, twin_search)):
            kept = {move_key(moves, i) for i in range(len(moves))}
            assert feasible_keys(problem, state, moves) == kept  # every candidate keeps the rules
            if len(twin_moves) and len(np.unique(geometry.robot_group)) == m:
                expected = feasible_keys(problem, twin_state, twin_moves)
                assert kept == expected
                compared += len(expected)
    assert compared > 100


def test_a_left_out_task_is_inserted_where_it_fits_and_never_moved_while_out():
    """The pool: a task that fits is inserted by the descent; moves never touch left-out tasks."""
    depots = [[0.0, 0.0], [0.0, 0.0]]
    tasks = [[0.1, 0.0], [0.2, 0.0], [0.0, 0.3], [5.0, 0.0]]
    rules = Constraints(2, 4, max_distance=[1.0, 1.0])
    problem = Problem(depots, tasks, constraints=rules)
    geometry = Geometry(problem)
    # task 2 left out although it fits; task 3 (10 away and back) fits nowhere
    state = SearchState(geometry, Objective(0.9), Solution(((0, 1), ())))
    assert state.pool().tolist() == [2, 3]
    assert state.left_out() == (2,)
    search = LocalSearch(geometry, geometry.task_neighbours(3), np.random.default_rng(0))
    x, y = search.pairs.both(np.arange(4))
    moves = neighbourhood(state, x, y, np.arange(4), search.empty_routes(state))
    assert not np.isin(moves.first, [2, 3]).any() and not np.isin(moves.anchor, [2, 3]).any()
    search.descend(state, None, deadline=np.inf)
    assert state.pool().tolist() == [3]
    assert state.route_of[2] >= 0
    assert violations(problem, state.to_solution()) == []


def test_key_prefers_fewer_high_priority_tasks_left_out_over_any_objective():
    """Leaving out a priority-5 task is worse than leaving out two priority-0 tasks."""
    depots = [[0.0, 0.0]]
    tasks = [[0.3, 0.0], [0.1, 0.0], [0.2, 0.0]]  # the priority-5 task is the farthest
    rules = Constraints(1, 3, priority=[5, 0, 0])
    geometry = Geometry(Problem(depots, tasks, constraints=rules))
    high_out = SearchState(geometry, Objective(0.9), Solution(((1, 2),)))
    lows_out = SearchState(geometry, Objective(0.9), Solution(((0,),)))
    assert high_out.left_out() == (1, 0)
    assert lows_out.left_out() == (0, 2)
    assert lows_out.key() < high_out.key()
    # the objective alone would keep the two near tasks (0.4 against 0.6)
    assert high_out.value() == pytest.approx(0.4) and lows_out.value() == pytest.approx(0.6)


def two_metric_problem(rng, n, m):
    """Durations on one matrix (uneven road speeds), lengths and the range on another."""
    points = rng.random((n + m, 2))
    distances = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    slowness = rng.uniform(0.5, 2.0, (n + m, n + m))
    durations = distances * (slowness + slowness.T) / 2  # symmetric, not proportional
    locations = np.arange(n + m)
    rules = Constraints(m, n, max_distance=rng.uniform(1.5, 3.0, m), speed=rng.uniform(0.5, 2, m))
    return Problem(
        points[n:],
        points[:n],
        TravelCosts(durations, locations),
        constraints=rules,
        distances=TravelCosts(distances, locations),
    )


def test_with_lengths_apart_from_times_the_filter_applies_the_range_to_lengths():
    """Durations matrix for the objective, distances matrix for max_distance: exactly the
    moves whose new routes keep their range (on distances) are generated."""
    rng = np.random.default_rng(12)
    compared = 0
    for _ in range(6):
        problem = two_metric_problem(rng, int(rng.integers(8, 18)), int(rng.integers(2, 4)))
        twin = problem.with_constraints(
            Constraints(problem.num_robots, problem.num_tasks, speed=problem.constraints.speed)
        )
        state, search, twin_state, twin_search = twin_searches(problem, twin, rng)
        assert state.geometry.lengths_apart and not twin_state.geometry.lengths_apart
        assert state.length_total == pytest.approx(state.to_solution().lengths(problem))
        for moves, twin_moves in zip(all_moves(state, search), all_moves(twin_state, twin_search)):
            kept = {move_key(moves, i) for i in range(len(moves))}
            expected = feasible_keys(problem, twin_state, twin_moves)
            assert kept == expected
            compared += len(expected)
        # and the whole search keeps the range on lengths while it optimises durations
        search.descend(state, None, deadline=np.inf)
        assert violations(problem, state.to_solution()) == []
    assert compared > 50
