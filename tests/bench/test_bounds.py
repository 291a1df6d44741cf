"""Tests of the certified lower bounds: never above brute-force optima, and what each one adds."""

import itertools

import numpy as np
import pytest

from service.bench.bounds import (
    BoundCache,
    BoundParams,
    farthest_round_trip,
    instance_bound,
    lagrangian_bound,
    single_depot,
)
from service.core import Constraints, Objective, Problem, TravelCosts


def _exact_route_lengths(problem: Problem, robot: int) -> np.ndarray:
    """Shortest route of ``robot`` over every subset of tasks (bitmask), by Held-Karp DP."""
    n = problem.num_tasks
    start, end = problem.depots[robot], problem.ends[robot]
    tasks = problem.tasks
    back = np.zeros(n) if problem.open_tour[robot] else np.hypot(*(tasks - end).T)
    out = np.hypot(*(tasks - start).T)
    between = np.hypot(*(tasks[:, None, :] - tasks[None, :, :]).transpose(2, 0, 1))
    # path[mask][last]: shortest path from the start through mask's tasks ending at last
    path = np.full((1 << n, n), np.inf)
    for t in range(n):
        path[1 << t][t] = out[t]
    for mask in range(1, 1 << n):
        for last in range(n):
            if not mask >> last & 1 or not np.isfinite(path[mask][last]):
                continue
            for nxt in range(n):
                if mask >> nxt & 1:
                    continue
                grown = mask | 1 << nxt
                path[grown][nxt] = min(path[grown][nxt], path[mask][last] + between[last, nxt])
    empty_leg = 0.0 if problem.open_tour[robot] else float(np.hypot(*(start - end)))
    best = np.array([empty_leg] + [float((path[mask] + back).min()) for mask in range(1, 1 << n)])
    return best


def brute_force(problem: Problem) -> tuple[float, float, float]:
    """(optimal makespan, optimal objective, least total length) over every allocation."""
    n, m = problem.num_tasks, problem.num_robots
    tables = [_exact_route_lengths(problem, j) for j in range(m)]
    objective = Objective()
    best = [np.inf, np.inf, np.inf]
    for owners in itertools.product(range(m), repeat=n):
        masks = [0] * m
        for task, robot in enumerate(owners):
            masks[robot] |= 1 << task
        lengths = np.array([tables[j][masks[j]] for j in range(m)])
        best[0] = min(best[0], float(lengths.max()))
        best[1] = min(best[1], objective(lengths))
        best[2] = min(best[2], float(lengths.sum()))
    return best[0], best[1], best[2]


def _random_problem(rng, n, m, kind):
    tasks = rng.random((n, 2))
    if kind == "single":
        return Problem(np.repeat(rng.random((1, 2)), m, axis=0), tasks)
    depots = rng.random((m, 2))
    if kind == "multi":
        return Problem(depots, tasks)
    if kind == "ends":
        return Problem(depots, tasks, ends=rng.random((m, 2)))
    return Problem(depots, tasks, open_tour=rng.random(m) < 0.5)


CASES = [
    (seed, n, m, kind)
    for seed, (n, m) in enumerate([(1, 1), (3, 1), (4, 2), (5, 2), (6, 3), (7, 2), (7, 3), (2, 3)])
    for kind in ("single", "multi", "ends", "open")
]


@pytest.mark.parametrize(("seed", "n", "m", "kind"), CASES)
def test_bounds_never_exceed_the_brute_force_optimum(seed, n, m, kind):
    """The makespan, objective and total bounds are at most the exact optima (n <= 7, m <= 3)."""
    problem = _random_problem(np.random.default_rng(seed), n, m, kind)
    best_makespan, best_objective, least_total = brute_force(problem)
    bound = instance_bound(problem, BoundParams(iterations=100))
    assert bound is not None
    assert bound.makespan <= best_makespan * (1 + 1e-9)
    assert bound.makespan >= bound.farthest_round_trip
    if single_depot(problem) and n >= 2:  # one robot of any kind has a single depot
        assert bound.lagrangian is not None and bound.forest is not None
        assert bound.total is not None and bound.objective is not None
        assert bound.lagrangian <= best_makespan * (1 + 1e-9)
        assert bound.total <= least_total * (1 + 1e-9)
        assert bound.objective <= best_objective * (1 + 1e-9)
        assert bound.lagrangian >= bound.forest
    else:
        assert bound.lagrangian is None and bound.objective is None


def test_fewer_tasks_than_robots_the_farthest_round_trip_is_the_optimum():
    """With n < m every task can have its own robot: the farthest round trip is exact."""
    problem = _random_problem(np.random.default_rng(11), 3, 5, "single")
    best_makespan, _, _ = brute_force(problem)
    bound = instance_bound(problem)
    assert bound is not None
    assert bound.makespan == pytest.approx(best_makespan)


def test_lagrangian_ascent_tightens_the_plain_forest_bound():
    """On a 60-task, 3-robot instance the penalties raise the forest bound strictly."""
    rng = np.random.default_rng(5)
    tasks, depot = rng.random((60, 2)), np.array([0.5, 0.5])
    makespan, total, forest, iterations = lagrangian_bound(depot, tasks, 3, BoundParams())
    assert iterations > 0
    assert makespan > forest * 1.01
    # every iterate is a bound: no ascent at all is the plain forest bound
    plain = lagrangian_bound(depot, tasks, 3, BoundParams(iterations=0))
    assert plain[0] == pytest.approx(forest) and plain[3] == 0


def test_farthest_round_trip_counts_each_robots_own_leg():
    """An empty route still pays its start -> end leg; an open tour pays no way back."""
    problem = Problem([[0.0, 0.0], [0.0, 0.0]], [[0.1, 0.0]], ends=[[0.0, 0.0], [3.0, 0.0]])
    assert farthest_round_trip(problem) == pytest.approx(3.0)
    open_tour = Problem([[0.0, 0.0]], [[0.4, 0.0]], open_tour=[True])
    assert farthest_round_trip(open_tour) == pytest.approx(0.4)


def test_no_bound_is_claimed_for_matrices_or_fleet_rules():
    """Travel-cost matrices and speeds (or limits, skills) get no bound."""
    rng = np.random.default_rng(2)
    tasks, depots = rng.random((4, 2)), np.zeros((2, 2))
    points = np.concatenate([tasks, depots])
    matrix = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    with_matrix = Problem(depots, tasks, TravelCosts(matrix, np.arange(6)))
    assert instance_bound(with_matrix) is None
    speeds = Constraints(2, 4, speed=[1.0, 2.0])
    assert instance_bound(Problem(depots, tasks, constraints=speeds)) is None


def test_the_cache_reads_bounds_back_instead_of_recomputing(tmp_path):
    """A second cache on the same file returns the same bound without running the ascent."""
    problem = _random_problem(np.random.default_rng(3), 30, 3, "single")
    path = tmp_path / "bounds.json"
    first = BoundCache(path)
    computed = first.get(problem)
    first.save()
    second = BoundCache(path)
    assert second.get(problem) == computed
    assert second.computed == 0
    other = BoundCache(path, BoundParams(iterations=5))  # other settings: another key
    assert other.get(problem) != computed and other.computed == 1
