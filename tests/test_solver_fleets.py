"""The composition root on real fleets: answers that break no rule, reasons that hold, and the
paper's problem answered exactly as before when no new field is used."""

import math

import numpy as np
import pytest

from service.core import Problem
from service.core.constraints import Constraints
from service.core.errors import InfeasibleError
from service.core.feasibility import UnassignedCode
from service.factory import build_solver
from service.search.state import left_out_counts
from service.solver import SolveOptions

SOLVER = build_solver("gnpn")
#: The time limit of the refined solves: never reached, so max_iterations alone ends each
#: search and the answers are the same on a loaded machine.
UNREACHED_MS = 300_000


def independent_check(problem, result):
    """Recompute every route from raw coordinates (no core function) and check every rule."""
    rules = problem.constraints
    n = problem.num_tasks
    seen = []
    for robot, route in enumerate(result.solution.routes):
        start = tuple(problem.depots[robot])
        stops = [tuple(problem.tasks[t]) for t in route]
        end = None if problem.open_tour[robot] else tuple(problem.ends[robot])
        points = [start, *stops] + ([end] if end is not None else [])
        legs = [math.dist(a, b) for a, b in zip(points[:-1], points[1:])]
        length = sum(legs)
        speed = float(rules.speed[robot])
        service = [float(rules.service_time[t]) for t in route]
        duration = length / speed + sum(service)
        clock, arrivals = 0.0, []
        for k in range(len(route)):
            clock += legs[k] / speed
            arrivals.append(clock)
            clock += service[k]
        assert result.lengths[robot] == pytest.approx(length, abs=1e-9)
        assert result.durations[robot] == pytest.approx(duration, abs=1e-9)
        assert result.arrival_times[robot].tolist() == pytest.approx(arrivals, abs=1e-9)
        assert length <= rules.max_distance[robot] * (1 + 1e-9) + 1e-9
        assert duration <= rules.max_duration[robot] * (1 + 1e-9) + 1e-9
        for task in route:
            needs = set(np.flatnonzero(rules.task_skills[task]))
            assert needs <= set(np.flatnonzero(rules.robot_skills[robot]))
        seen += list(route)
    assert len(seen) == len(set(seen))
    assert result.makespan == pytest.approx(max(result.durations), abs=1e-12)
    left_out = sorted(set(range(n)) - set(seen))
    assert sorted(u.task for u in result.unassigned) == left_out
    for entry in result.unassigned:
        task = entry.task
        skilled = [
            j
            for j in range(problem.num_robots)
            if set(np.flatnonzero(rules.task_skills[task]))
            <= set(np.flatnonzero(rules.robot_skills[j]))
        ]
        alone = []
        for j in skilled:
            back = 0.0 if problem.open_tour[j] else math.dist(problem.tasks[task], problem.ends[j])
            trip = math.dist(problem.depots[j], problem.tasks[task]) + back
            if trip <= rules.max_distance[j] and (
                trip / rules.speed[j] + rules.service_time[task] <= rules.max_duration[j]
            ):
                alone.append(j)
        if not skilled:
            assert entry.code is UnassignedCode.NO_SKILLED_ROBOT
        elif not alone:
            assert entry.code is UnassignedCode.UNREACHABLE
        else:
            assert entry.code is UnassignedCode.CAPACITY_EXHAUSTED
    return left_out


def random_fleet(rng, n, m):
    rules = Constraints(
        m,
        n,
        speed=rng.uniform(0.5, 2.0, m),
        max_distance=np.where(rng.random(m) < 0.7, rng.uniform(1.0, 4.0, m), np.inf),
        max_duration=np.where(rng.random(m) < 0.5, rng.uniform(1.0, 4.0, m), np.inf),
        service_time=rng.uniform(0.0, 0.08, n),
        robot_skills=rng.random((m, 3)) < 0.5,
        task_skills=rng.random((n, 3)) < 0.15,
        priority=rng.integers(0, 4, n),
    )
    depots = np.repeat(rng.random((1, 2)), m, axis=0) if rng.random() < 0.5 else rng.random((m, 2))
    ends = np.where(rng.random((m, 1)) < 0.5, rng.random((m, 2)), depots)
    open_tour = rng.random(m) < 0.25
    # a limit below the robot's own start -> end leg is an invalid problem: keep above it
    legs = np.where(open_tour, 0.0, np.hypot(*(ends - depots).T))
    rules = Constraints(
        m,
        n,
        speed=rules.speed,
        max_distance=np.maximum(rules.max_distance, 1.2 * legs),
        max_duration=np.maximum(rules.max_duration, 1.2 * legs / rules.speed),
        service_time=rules.service_time,
        robot_skills=rules.robot_skills,
        task_skills=rules.task_skills,
        priority=rules.priority,
    )
    return Problem(depots, rng.random((n, 2)), ends=ends, open_tour=open_tour, constraints=rules)


@pytest.mark.parametrize("seed", range(12))
def test_any_fleet_gets_a_valid_answer_whose_left_out_tasks_are_justified(seed):
    """Random fleets with every field: fast path and search both keep every rule and explain
    each left-out task with the code that applies; the search leaves out no more (counted
    from the highest priority down)."""
    rng = np.random.default_rng([21, seed])
    problem = random_fleet(rng, int(rng.integers(5, 60)), int(rng.integers(1, 6)))
    fast = SOLVER.solve(problem, SolveOptions(seed=seed))
    refined = SOLVER.solve(
        problem, SolveOptions(time_limit_ms=UNREACHED_MS, max_iterations=30, seed=seed)
    )
    fast_out = independent_check(problem, fast)
    refined_out = independent_check(problem, refined)
    assert left_out_counts(problem, np.array(refined_out, dtype=int)) <= left_out_counts(
        problem, np.array(fast_out, dtype=int)
    )


def test_unit_rules_answer_exactly_as_the_plain_problem():
    """Explicit default fields (ends = depots, speed 1, no service) change nothing at all."""
    rng = np.random.default_rng(5)
    for fleet_depots in (np.repeat(rng.random((1, 2)), 6, axis=0), rng.random((6, 2))):
        tasks = rng.random((70, 2))
        plain = Problem(fleet_depots, tasks)
        explicit = Problem(
            fleet_depots,
            tasks,
            ends=fleet_depots.copy(),
            open_tour=np.zeros(6, dtype=bool),
            constraints=Constraints(6, 70, speed=np.ones(6), service_time=np.zeros(70)),
        )
        for options in (
            SolveOptions(),
            SolveOptions(time_limit_ms=UNREACHED_MS, max_iterations=40),
        ):
            a, b = SOLVER.solve(plain, options), SOLVER.solve(explicit, options)
            assert a.solution == b.solution
            assert a.objective == b.objective and a.makespan == b.makespan
            assert a.durations.tolist() == a.lengths.tolist()


def test_a_range_that_the_unconstrained_answer_meets_leaves_no_task_out():
    """max_distance at 1.1x the unconstrained longest route: a feasible plan exists, and every
    path (fast and search) serves every task."""
    for seed in range(3):
        rng = np.random.default_rng([4, seed])
        plain = Problem(np.repeat(rng.random((1, 2)), 5, axis=0), rng.random((100, 2)))
        limit = 1.1 * SOLVER.solve(plain, SolveOptions()).lengths.max()
        limited = plain.with_constraints(Constraints(5, 100, max_distance=np.full(5, limit)))
        for options in (
            SolveOptions(),
            SolveOptions(time_limit_ms=UNREACHED_MS, max_iterations=20),
        ):
            result = SOLVER.solve(limited, options)
            assert result.unassigned == ()
            assert result.lengths.max() <= limit * (1 + 1e-9)


def test_not_allowing_unassigned_tasks_raises_with_every_reason():
    """allow_unassigned False: a plan that must leave tasks out is an InfeasibleError."""
    rules = Constraints(
        1, 3, max_distance=[3.0], robot_skills=[[False]], task_skills=[[False], [True], [False]]
    )
    problem = Problem([[0.0, 0.0]], [[1.0, 0.0], [0.5, 0.0], [5.0, 0.0]], constraints=rules)
    with pytest.raises(InfeasibleError) as caught:
        SOLVER.solve(problem, SolveOptions(allow_unassigned=False))
    codes = {u.task: u.code for u in caught.value.unassigned}
    assert codes == {1: UnassignedCode.NO_SKILLED_ROBOT, 2: UnassignedCode.UNREACHABLE}
    allowed = SOLVER.solve(problem, SolveOptions())
    assert allowed.solution.routes == ((0,),)


def test_heterogeneous_speeds_balance_durations_not_lengths():
    """A robot twice as fast gets about twice the travel: durations are what the plan balances."""
    rng = np.random.default_rng(7)
    problem = Problem(
        np.repeat([[0.5, 0.5]], 2, axis=0),
        rng.random((80, 2)),
        constraints=Constraints(2, 80, speed=[1.0, 2.0]),
    )
    result = SOLVER.solve(problem, SolveOptions(time_limit_ms=UNREACHED_MS, max_iterations=50))
    assert result.lengths[1] > 1.5 * result.lengths[0]
    assert result.durations.max() < 1.1 * result.durations.min()


def test_two_matrices_keep_the_range_on_distances_while_balancing_durations():
    """Durations matrix for the objective, distances matrix for lengths and max_distance."""
    from service.core import TravelCosts

    rng = np.random.default_rng(9)
    n, m = 50, 4
    points = rng.random((n + 1, 2))
    distances = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    slowness = rng.uniform(0.5, 3.0, (n + 1, n + 1))
    durations = distances * (slowness + slowness.T) / 2
    locations = np.concatenate([np.arange(n), np.zeros(m, dtype=int) + n])
    problem = Problem(
        np.repeat(points[n:], m, axis=0),
        points[:n],
        TravelCosts(durations, locations),
        constraints=Constraints(m, n, max_distance=np.full(m, 2.2)),
        distances=TravelCosts(distances, locations),
    )
    for options in (SolveOptions(), SolveOptions(time_limit_ms=UNREACHED_MS, max_iterations=30)):
        result = SOLVER.solve(problem, options)
        for robot, route in enumerate(result.solution.routes):
            path = [n, *route, n]
            length = sum(distances[a, b] for a, b in zip(path[:-1], path[1:]))
            time = sum(durations[a, b] for a, b in zip(path[:-1], path[1:]))
            assert result.lengths[robot] == pytest.approx(length)
            assert result.durations[robot] == pytest.approx(time)
            assert length <= 2.2 * (1 + 1e-9)
        assert not result.unassigned or all(
            u.code is not UnassignedCode.NO_SKILLED_ROBOT for u in result.unassigned
        )
