"""Pair-aware search moves: exact claimed durations, best places and capacity/precedence kept."""

import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.core import Objective, Problem, Solution, TravelCosts
from service.core.constraints import Constraints
from service.core.segments import load_profile
from service.routing import LKHSolver
from service.search import LocalSearchRefiner
from service.search.pairs import PairRules, PairSearch, needs_pair_search, route_value
from service.search.state import Geometry

OBJECTIVE = Objective(0.9)


def pair_problem(
    seed: int,
    plain: int = 4,
    shipments: int = 6,
    robots: int = 3,
    capacity: float | None = 2.0,
    windows: bool = False,
    fleet: bool = False,
    matrix: bool = False,
    loads: bool = True,
    multi: bool = False,
    limits: bool = False,
) -> Problem:
    """Plain tasks then shipments (pickup node, delivery node) with one or two load
    dimensions; optionally windows and shifts, speeds / service / other ends / open tours, or
    an asymmetric travel-cost matrix (with ``limits``: distance and duration limits, the
    distance on a matrix of its own); ``multi``: two windows for some tasks."""
    rng = np.random.default_rng(seed)
    n, m = plain + 2 * shipments, robots
    dims = 2 if seed % 2 else 1
    pair = np.full(n, -1, dtype=np.int64)
    amount = np.zeros((n, dims))
    delivery = np.zeros((n, dims))
    pickup = np.zeros((n, dims))
    for s in range(shipments):
        p, d = plain + 2 * s, plain + 2 * s + 1
        pair[p], pair[d] = d, p
        amount[p] = amount[d] = rng.integers(0, 2, dims) + (rng.random(dims) < 0.7)
    if loads:
        delivery[:plain] = rng.integers(0, 2, (plain, dims))
        pickup[:plain] = rng.integers(0, 2, (plain, dims))
    cap = np.full((m, dims), np.inf if capacity is None else capacity)
    if capacity is not None:
        cap[0] += 1  # robots of different capacities
    extra: dict = {}
    if windows:
        spans = []
        for _ in range(n):
            if rng.random() < 0.4:
                spans.append(None)
            else:
                a = float(rng.random() * 3)
                if multi and rng.random() < 0.5:
                    spans.append([[a, a + 0.5], [a + 1.5, a + 3.0]])
                else:
                    spans.append([[a, a + 1.0 + 2 * float(rng.random())]])
        extra["time_windows"] = spans
        extra["shift"] = [[0.0, 9.0 + j] for j in range(m)]
    if fleet or windows:
        extra["service_time"] = rng.random(n) * 0.1
        extra["speed"] = rng.random(m) + 0.5
    if limits:
        extra["max_distance"] = rng.uniform(3.0, 6.0, m)
        extra["max_duration"] = rng.uniform(4.0, 9.0, m)
    rules = Constraints(
        m, n, capacity=cap, delivery=delivery, pickup=pickup, amount=amount, pair=pair, **extra
    )
    depots, tasks = rng.random((m, 2)), rng.random((n, 2))
    if matrix:
        locations = n + m
        costs = TravelCosts(rng.random((locations, locations)) * 2 + 0.1, np.arange(locations))
        lengths = None
        if limits:
            lengths = TravelCosts(rng.random((locations, locations)) + 0.1, np.arange(locations))
        return Problem(depots, tasks, costs, constraints=rules, distances=lengths)
    where = {}
    if fleet:
        where = {"ends": rng.random((m, 2)), "open_tour": np.arange(m) == m - 1}
    return Problem(depots, tasks, constraints=rules, **where)


def route_errors(problem: Problem, robot: int, route) -> list[str]:
    """Capacity and precedence recomputed from the raw constraints (not the search's)."""
    rules = problem.constraints
    route = [int(t) for t in route]
    errors = []
    where = {t: i for i, t in enumerate(route)}
    for t in route:
        partner = int(rules.pair[t])
        if partner >= 0:
            if partner not in where:
                errors.append(f"half pair {t}")
            elif int(rules.role[t]) == 1 and where[partner] < where[t]:
                errors.append(f"delivery {partner} before pickup {t}")
    load = np.zeros(rules.capacity.shape[1])
    for t in route:
        if rules.pair[t] < 0:
            load = load + rules.delivery[t]
    loads = [load.copy()]
    for t in route:
        if rules.pair[t] < 0:
            load = load + rules.pickup[t] - rules.delivery[t]
        elif rules.role[t] == 1:
            load = load + rules.amount[t]
        else:
            load = load - rules.amount[t]
        loads.append(load.copy())
    for value in loads:
        if (value > rules.capacity[robot] + 1e-9).any() or (value < -1e-9).any():
            errors.append(f"load {value} beyond {rules.capacity[robot]}")
            break
    return errors


def start_state(problem: Problem, seed: int = 0):
    geometry = Geometry(problem)
    search = PairSearch(geometry, geometry.task_neighbours(6), np.random.default_rng(seed))
    empty = Solution(tuple(() for _ in range(problem.num_robots)))
    state = search.new_state(OBJECTIVE, empty)
    search.insert_pool(state, np.zeros(problem.num_robots, dtype=bool), deadline=np.inf)
    return geometry, search, state


CASES = st.fixed_dictionaries(
    {
        "seed": st.integers(0, 10_000),
        "capacity": st.sampled_from([1.0, 2.0, 3.0, None]),
        "windows": st.booleans(),
        "fleet": st.booleans(),
        "matrix": st.booleans(),
        "loads": st.booleans(),
        "multi": st.booleans(),
        "limits": st.booleans(),
    }
)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(CASES)
def test_every_pair_move_claims_its_exact_durations(case):
    """Every relocation and exchange keeps pairs and loads, and claims the exact new durations."""
    problem = pair_problem(**case)
    assert needs_pair_search(problem)
    geometry, search, state = start_state(problem, case["seed"])
    heads = search.heads(np.flatnonzero(state.route_of[: problem.num_tasks] >= 0))
    moves = search.unit_moves(state, heads, anywhere=True)
    for k in range(len(moves)):
        a, b = int(moves.route_a[k]), int(moves.route_b[k])
        scored_a, scored_b = float(moves.new_a[k]), float(moves.new_b[k])
        side_a, side_b = moves.sides[k]
        seq_a, seq_b = side_a.sequence, side_b.sequence
        assert route_errors(problem, a, seq_a) == []
        assert route_errors(problem, b, seq_b) == []
        search.confirm(state, moves, k)  # the claim becomes the from-scratch evaluation
        assert side_a.exact() is not None and side_b.exact() is not None
        routes = [list(s) for s in state.sequences]
        routes[a], routes[b] = list(seq_a), list(seq_b)
        solution = Solution.from_lists(routes)
        values = solution.values(problem)  # the core's evaluation, not the search's
        assert values[a] == pytest.approx(moves.new_a[k], rel=1e-12, abs=1e-12)
        assert values[b] == pytest.approx(moves.new_b[k], rel=1e-12, abs=1e-12)
        # the score that ranked the candidate differs from it by rounding only
        assert scored_a == pytest.approx(values[a], rel=1e-9, abs=1e-9)
        assert scored_b == pytest.approx(values[b], rel=1e-9, abs=1e-9)
        claimed = state.pair_values(
            moves.route_a[k : k + 1],
            moves.route_b[k : k + 1],
            moves.new_a[k : k + 1],
            moves.new_b[k : k + 1],
        )[0]
        after = state.copy()
        after.set_route(a, seq_a)
        after.set_route(b, seq_b)
        assert after.value() == pytest.approx(claimed, rel=1e-12, abs=1e-12)


def _all_places(base: list[int], nodes: list[int]):
    k = len(base)
    if len(nodes) == 1:
        for a in range(k + 1):
            yield base[:a] + nodes + base[a:]
        return
    for a in range(k + 1):
        for b in range(a, k + 1):
            yield base[:a] + nodes[:1] + base[a:b] + nodes[1:] + base[b:]


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(CASES)
def test_best_insertion_is_the_best_valid_place(case):
    """A unit's best insertion is the shortest valid place among all of them (None if none)."""
    problem = pair_problem(**case)
    geometry, search, state = start_state(problem, case["seed"])
    moves, rules = search.pair_moves, search.rules
    for robot in range(problem.num_robots):
        sequence = state.sequences[robot]
        for head in rules.units(sequence).tolist()[:4]:
            base = rules.without(sequence, head)
            found = moves.best_insertion(robot, base, head)
            best = np.inf
            for order in _all_places(base.tolist(), rules.nodes(head)):
                errors = route_errors(problem, robot, order)
                value = route_value(geometry, robot, np.array(order))
                if not errors and moves.fits(robot, value):
                    best = min(best, value.duration)
            if not np.isfinite(best):
                assert found is None
                continue
            assert found is not None
            assert route_errors(problem, robot, found.sequence) == []
            exact = found.exact()
            assert exact is not None
            assert exact.duration == pytest.approx(best, rel=1e-12, abs=1e-12)
            assert found.duration == pytest.approx(best, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize(
    "case",
    [
        {"seed": 1, "capacity": 1.0},
        {"seed": 2, "capacity": 3.0, "windows": True},
        {"seed": 3, "capacity": None, "fleet": True},
        {"seed": 4, "capacity": 2.0, "matrix": True},
        {"seed": 5, "capacity": 2.0, "shipments": 0, "plain": 24},
        {"seed": 6, "capacity": 2.0, "windows": True, "multi": True, "limits": True},
    ],
)
def test_refined_plans_keep_pairs_and_capacity(case):
    """A fixed-iteration search keeps pairs, loads and windows and is never worse."""
    problem = pair_problem(**{"plain": 6, "shipments": 12, "robots": 3, **case})
    _, _, state = start_state(problem)
    start = state.to_solution()
    refiner = LocalSearchRefiner(tour_solver=LKHSolver())
    deadline = time.perf_counter() + 300.0
    result = refiner.refine(problem, [start], OBJECTIVE, deadline, 0, 20)
    solution = result.solution
    served = [t for route in solution.routes for t in route]
    assert len(served) == len(set(served))
    for robot, route in enumerate(solution.routes):
        assert route_errors(problem, robot, route) == []
    left_before = problem.num_tasks - sum(len(r) for r in start.routes)
    left_after = problem.num_tasks - len(served)
    assert left_after <= left_before
    if left_after == left_before:
        assert OBJECTIVE(solution.values(problem)) <= OBJECTIVE(start.values(problem)) + 1e-9


def test_a_pair_refine_is_reproducible():
    """Fixed seed and iterations: the same plan twice."""
    problem = pair_problem(5, plain=5, shipments=10, robots=3, capacity=2.0)
    _, _, state = start_state(problem)
    refiner = LocalSearchRefiner(tour_solver=LKHSolver())
    plans = [
        refiner.refine(
            problem, [state.to_solution()], OBJECTIVE, time.perf_counter() + 300.0, 7, 10
        ).solution.routes
        for _ in range(2)
    ]
    assert plans[0] == plans[1]


@pytest.mark.parametrize("seed", range(8))
def test_the_search_load_profile_is_the_core_rule(seed):
    """The search's per-node load rows give the core's load profile, bit for bit."""
    problem = pair_problem(seed, loads=bool(seed % 2))
    rules = PairRules(Geometry(problem))
    rng = np.random.default_rng(seed)
    for _ in range(20):
        sequence = rng.permutation(problem.num_tasks)[: rng.integers(0, problem.num_tasks + 1)]
        expected = load_profile(
            rules.delivery[sequence],
            rules.pickup[sequence],
            rules.amount[sequence],
            rules.role[sequence],
        )
        assert np.array_equal(rules.profile(sequence), expected)
