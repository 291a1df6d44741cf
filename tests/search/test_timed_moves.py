"""With windows and shifts every move's claimed end times are the exact recomputed ones."""

import numpy as np
import pytest

from service.core import Objective, Problem, Solution
from service.core.constraints import Constraints
from service.search.moves import (
    Candidates,
    NeighbourPairs,
    anywhere_relocations,
    apply_candidate,
    neighbourhood,
)
from service.search.repair import construct
from service.search.state import Geometry, SearchState


def _problem(seed: int, multi: bool, speeds: bool, free: bool) -> Problem:
    rng = np.random.default_rng(seed)
    n, m = 25, 4
    windows = []
    for _ in range(n):
        if rng.random() < 0.3:
            windows.append(None)
            continue
        a = float(rng.random() * 3)
        if multi and rng.random() < 0.5:
            windows.append([[a, a + 0.3], [a + 1, a + 1.6]])
        else:
            windows.append([[a, a + 0.8 + float(rng.random())]])
    rules = Constraints(
        m,
        n,
        time_windows=windows,
        shift=[[0.1 * j, 7.0 + j] for j in range(m)],
        service_time=rng.random(n) * 0.1,
        speed=(rng.random(m) + 0.5) if speeds else None,
    )
    extra = {}
    if free:
        extra = {"ends": rng.random((m, 2)), "open_tour": np.array([False, True, False, False])}
    return Problem(rng.random((m, 2)), rng.random((n, 2)), constraints=rules, **extra)


@pytest.mark.parametrize(
    "seed, multi, speeds, free",
    [
        (0, False, False, False),
        (1, True, False, False),
        (2, False, True, True),
        (3, True, True, True),
        (4, False, False, True),
    ],
)
def test_every_claimed_end_time_is_exact(seed, multi, speeds, free):
    """Segment, swap, 2-opt* and anywhere relocations: apply each candidate and recompute the
    two routes' schedules from scratch; the claimed end times match (O(1) segments with one
    window and equal speeds, forward evaluation otherwise)."""
    problem = _problem(seed, multi, speeds, free)
    geometry = Geometry(problem)
    assert geometry.segmented == (not multi and not speeds)
    state = SearchState(geometry, Objective(0.9), construct(problem, Objective(0.9), geometry))
    n = problem.num_tasks
    pairs = NeighbourPairs(geometry.task_neighbours(8))
    x, y = pairs.forward(np.arange(n))
    moves = Candidates.concatenate(
        [
            neighbourhood(state, x, y, np.arange(n), np.flatnonzero(state.sizes == 0)),
            anywhere_relocations(state, np.arange(n)),
        ]
    )
    assert len(moves) > 30
    for k in range(len(moves)):
        route_a, seq_a, _, route_b, seq_b, _ = apply_candidate(state, moves, k)
        routes = list(state.sequences)
        routes[route_a], routes[route_b] = seq_a, seq_b
        schedules = Solution.from_lists(routes).schedules(problem)
        for robot, claimed in ((route_a, moves.new_a[k]), (route_b, moves.new_b[k])):
            schedule = schedules[robot]
            assert schedule.feasible  # infeasible candidates are never generated
            assert claimed == pytest.approx(schedule.end_time, rel=1e-9, abs=1e-12)


def test_insertion_claims_are_exact():
    """Every insertion position's claimed objective is the recomputed one (inf: infeasible)."""
    from service.search.local_search import LocalSearch

    problem = _problem(7, True, False, False)
    geometry = Geometry(problem)
    objective = Objective(0.9)
    solution = construct(problem, objective, geometry)
    routes = [list(r) for r in solution.routes]
    task = routes[0].pop(len(routes[0]) // 2)
    state = SearchState(geometry, objective, Solution.from_lists(routes))
    state.unroute(np.array([task]))
    search = LocalSearch(
        geometry, np.zeros((problem.num_tasks, 0), dtype=np.int64), np.random.default_rng(0)
    )
    nodes, robots, values = search.insertion_costs(state, task)
    for node, robot, value in zip(nodes.tolist(), robots.tolist(), values.tolist()):
        trial = [list(r) for r in state.sequences]
        cut = int(state.position[node])
        trial[robot] = trial[robot][:cut] + [task] + trial[robot][cut:]
        schedules = Solution.from_lists(trial).schedules(problem)
        if not schedules[robot].feasible:
            assert value == np.inf
            continue
        ends = np.array([s.end_time for s in schedules])
        assert value == pytest.approx(objective(ends), rel=1e-9)


@pytest.mark.parametrize("timed", [False, True])
def test_claimed_objective_with_a_reassignment_cost_is_exact(timed):
    """With previous robots and a reassignment cost, every move's claimed objective (end
    times or durations, plus the cost of each task off its previous robot) equals the
    objective recomputed from the applied move's routes."""
    from service.search.state import solution_rank

    base = _problem(11, True, True, False)
    rng = np.random.default_rng(5)
    n, m = base.num_tasks, base.num_robots
    previous = np.where(rng.random(n) < 0.7, rng.integers(0, m, n), -1)
    changes = {"previous_robot": previous, "reassignment_cost": 0.37}
    if not timed:
        changes.update(time_windows=None, shift=None)
    rules = base.constraints.replaced(**changes)
    problem = base.with_constraints(rules)
    geometry = Geometry(problem)
    assert geometry.has_reassignment and geometry.timed == timed
    objective = Objective(0.9)
    state = SearchState(geometry, objective, construct(problem, objective, geometry))
    pairs = NeighbourPairs(geometry.task_neighbours(8))
    x, y = pairs.forward(np.arange(n))
    moves = neighbourhood(state, x, y, np.arange(n), np.flatnonzero(state.sizes == 0))
    claimed = state.pair_values(moves.route_a, moves.route_b, moves.new_a, moves.new_b, moves.moved)
    assert solution_rank(problem, state.to_solution(), objective)[1] == pytest.approx(state.value())
    for k in range(len(moves)):
        route_a, seq_a, _, route_b, seq_b, _ = apply_candidate(state, moves, k)
        routes = list(state.sequences)
        routes[route_a], routes[route_b] = seq_a, seq_b
        actual = solution_rank(problem, Solution.from_lists(routes), objective)[1]
        assert claimed[k] == pytest.approx(actual, rel=1e-9)


@pytest.mark.parametrize(
    "seed, multi, speeds", [(8, True, False), (9, False, True), (10, True, True)]
)
def test_pieces_and_stopping_at_the_stored_schedule_change_no_end(seed, multi, speeds):
    """Without segments the rest of a route is read from its tail's piecewise end function
    (at its own robot's speed), or a candidate stops being timed once it starts a stop of
    the rest between the stored start and the latest start: the ends (inf included) are
    those of timing every stop forward, for random prefixes, inserted stops and suffixes."""
    problem = _problem(seed, multi, speeds, free=True)
    geometry = Geometry(problem)
    assert not geometry.segmented
    state = SearchState(geometry, Objective(0.9), construct(problem, Objective(0.9), geometry))
    rng = np.random.default_rng(seed)
    n, m, count = problem.num_tasks, problem.num_robots, 3000
    routed = np.flatnonzero(state.route_of[:n] >= 0)
    robots = rng.integers(0, m, count)
    prefix = np.where(rng.random(count) < 0.2, n + robots, rng.choice(routed, count))
    middle = np.where(rng.random((count, 2)) < 0.4, rng.integers(0, n, (count, 2)), -1)
    suffix = np.where(rng.random(count) < 0.15, -1, rng.choice(routed, count))
    ends = state.timed_ends(robots, prefix, middle, suffix)
    assert state.piece_known[:, routed].any(axis=0).all()  # every tail read at some speed
    state.piece_known[:] = False  # no tail read from its pieces
    stopping = state.timed_ends(robots, prefix, middle, suffix)
    state.latest_begin[:] = -np.inf  # no candidate ever stops early
    forward = state.timed_ends(robots, prefix, middle, suffix)
    assert np.isfinite(ends).sum() > 100
    for claimed in (ends, stopping):
        np.testing.assert_array_equal(np.isfinite(claimed), np.isfinite(forward))
        finite = np.isfinite(claimed)
        np.testing.assert_allclose(claimed[finite], forward[finite], rtol=1e-12, atol=1e-12)
