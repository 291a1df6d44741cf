"""Loads and shipments along a route: the segment algebra, the profile and the validator agree
with a plain recomputation from the raw arrays."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.core import Constraints, InvalidSolutionError, Problem, Solution
from service.core.feasibility import violations
from service.core.segments import LoadSegment, load_profile, route_load_segment


def _instance(seed: int, plain: int, shipments: int, dims: int, robots: int):
    """Random plain tasks (delivery/pickup) then shipments (pickup 2s, delivery 2s + 1)."""
    rng = np.random.default_rng(seed)
    n = plain + 2 * shipments
    delivery = np.zeros((n, dims))
    pickup = np.zeros((n, dims))
    amount = np.zeros((n, dims))
    delivery[:plain] = rng.integers(0, 3, (plain, dims))
    pickup[:plain] = rng.integers(0, 3, (plain, dims))
    sizes = rng.integers(0, 4, (shipments, dims))
    amount[plain::2] = sizes
    amount[plain + 1 :: 2] = sizes
    pair = np.full(n, -1)
    pair[plain::2] = np.arange(plain + 1, n, 2)
    pair[plain + 1 :: 2] = np.arange(plain, n, 2)
    capacity = rng.integers(0, 8, (robots, dims)).astype(float)
    rules = Constraints(
        robots, n, capacity=capacity, delivery=delivery, pickup=pickup, amount=amount, pair=pair
    )
    problem = Problem(rng.random((robots, 2)), rng.random((n, 2)), constraints=rules)
    return problem, rng


def _raw_check(problem: Problem, routes) -> bool:
    """The rules recomputed in plain Python from the raw arrays, stop by stop."""
    rules = problem.constraints
    where = {}
    for robot, route in enumerate(routes):
        for position, task in enumerate(route):
            where[task] = (robot, position)
    for task, (robot, position) in where.items():
        other = int(rules.pair[task])
        if other < 0:
            continue
        if other not in where or where[other][0] != robot:
            return False
        pickup_first = task < other  # the pair's lower index is the pickup
        if (where[other][1] > position) != pickup_first:
            return False
    for robot, route in enumerate(routes):
        dims = rules.num_dimensions
        load = [sum(rules.delivery[t, d] for t in route if rules.pair[t] < 0) for d in range(dims)]
        points = [list(load)]
        for task in route:
            for d in range(dims):
                if rules.pair[task] < 0:
                    load[d] += rules.pickup[task, d] - rules.delivery[task, d]
                elif task < rules.pair[task]:
                    load[d] += rules.amount[task, d]
                else:
                    load[d] -= rules.amount[task, d]
            points.append(list(load))
        for point in points:
            for d in range(dims):
                if point[d] < 0 or point[d] > rules.capacity[robot, d]:
                    return False
    return True


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(0, 10_000),
    st.integers(0, 4),
    st.integers(0, 4),
    st.integers(1, 3),
    st.integers(1, 3),
)
def test_validator_and_segments_agree_with_a_raw_recomputation(seed, plain, shipments, dims, m):
    """Random shipments, capacities and routes: Solution.validate, violations and the load
    segments say "feasible" exactly when the stop-by-stop recomputation does."""
    problem, rng = _instance(seed, plain, shipments, dims, m)
    n = problem.num_tasks
    owner = rng.integers(0, m, n)
    if rng.random() < 0.5:  # mostly whole pairs, so that feasible plans occur
        owner[plain + 1 :: 2] = owner[plain::2]
    routes = [list(rng.permutation(np.flatnonzero(owner == r))) for r in range(m)]
    solution = Solution.from_lists(routes)
    expected = _raw_check(problem, routes)
    assert (violations(problem, solution) == []) == expected
    if expected:
        solution.validate(problem)
    else:
        with pytest.raises(InvalidSolutionError):
            solution.validate(problem)
    rules = problem.constraints
    for route in routes:
        rows = np.asarray(route, dtype=np.int64)
        args = (rules.delivery[rows], rules.pickup[rows], rules.amount[rows], rules.role[rows])
        profile = load_profile(*args)
        segment = route_load_segment(*args)
        assert np.allclose(segment.load, profile.max(axis=0))
        assert np.allclose(segment.least, profile.min(axis=0))
        assert np.allclose(segment.delivery, profile[0])
        assert np.allclose(segment.pickup, profile[-1])
        # concatenation is associative: any split point gives the same segment
        cut = int(rng.integers(0, len(route) + 1))
        left = route_load_segment(*(a[:cut] for a in args))
        right = route_load_segment(*(a[cut:] for a in args))
        merged = left.merge(right)
        for field in ("delivery", "pickup", "load", "least"):
            assert np.allclose(getattr(merged, field), getattr(segment, field))


def test_merge_is_vectorised_over_candidates():
    """A batch of stretches merges with a batch in one call, entry by entry."""
    stops = LoadSegment.stops(
        np.array([[1.0], [0.0], [0.0]]),
        np.array([[0.0], [0.0], [0.0]]),
        np.array([[0.0], [2.0], [2.0]]),
        np.array([0, 1, 2]),
    )
    merged = stops.merge(stops)  # each stop followed by itself
    assert merged.load[:, 0].tolist() == [2.0, 4.0, 0.0]
    assert merged.least[:, 0].tolist() == [0.0, 0.0, -4.0]


def _one_pair(capacity: float) -> Problem:
    rules = Constraints(
        2, 3, capacity=[[capacity], [capacity]], amount=[[0], [2], [2]], pair=[-1, 2, 1]
    )
    return Problem([[0, 0], [1, 1]], [[0, 1], [1, 0], [2, 2]], constraints=rules)


@pytest.mark.parametrize(
    ("routes", "capacity", "message"),
    [
        ([[0, 1], [2]], 5.0, "another route"),
        ([[0, 1], []], 5.0, "another route"),
        ([[2, 1, 0], []], 5.0, "come before"),
        ([[1, 0, 2], []], 1.0, "capacity"),
    ],
)
def test_solution_validation_refuses_half_pairs_wrong_order_and_excess(routes, capacity, message):
    """A pickup without its delivery on its route, a delivery first, a load over capacity."""
    problem = _one_pair(capacity)
    with pytest.raises(InvalidSolutionError, match=message):
        Solution.from_lists(routes).validate(problem, allow_unassigned=True)


def test_a_whole_pair_in_order_within_capacity_is_valid():
    """Pickup, then delivery, on one route, the amount within capacity: valid; loads listed."""
    problem = _one_pair(2.0)
    solution = Solution.from_lists([[1, 0, 2], []])
    solution.validate(problem)
    assert solution.loads(problem)[0][:, 0].tolist() == [0.0, 2.0, 2.0, 0.0]
    assert solution.loads(problem)[1].shape == (1, 1)
