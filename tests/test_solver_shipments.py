"""The solver with shipments and capacities: every answer keeps pairs whole, pickup first, the
load within capacity, with windows and on a matrix; what is left out has its code."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.core import Constraints, Problem
from service.core.feasibility import UnassignedCode, violations
from service.core.generators import random_shipments
from service.core.warehouse import warehouse_problem
from service.factory import build_solver
from service.solver import SolveOptions


@pytest.fixture(scope="module")
def solver():
    return build_solver("gnpn")


def _check(problem, result):
    """Valid, every left-out node with its pair, both nodes with one code."""
    result.solution.validate(problem, allow_unassigned=True)
    assert violations(problem, result.solution) == []
    rules = problem.constraints
    codes = {u.task: u.code for u in result.unassigned}
    for task, code in codes.items():
        if rules.pair[task] >= 0:
            assert codes[int(rules.pair[task])] == code


@pytest.mark.parametrize("capacity", [1.0, 3.0, np.inf])
def test_pairs_are_served_whole_in_order_within_capacity(solver, capacity):
    """30 shipments, 4 robots, capacity 1, 3 and unlimited: every shipment served, valid."""
    problem = random_shipments(np.random.default_rng(5), 30, 4, capacity)
    result = solver.solve(problem, SolveOptions())
    _check(problem, result)
    assert result.unassigned == ()
    loads = result.loads
    assert len(loads) == 4 and all(
        len(load) == len(r) + 1 for load, r in zip(loads, result.solution.routes)
    )
    assert all((load <= capacity).all() and (load >= 0).all() for load in loads)


def test_pairs_with_time_windows_keep_every_window(solver):
    """Shipments with windows: the answer keeps the windows, pairs and capacity."""
    problem = random_shipments(np.random.default_rng(6), 20, 4, 2.0, window_width=1.5)
    result = solver.solve(problem, SolveOptions())
    _check(problem, result)
    assert len(result.unassigned) < problem.num_tasks


def test_pairs_on_a_warehouse_matrix(solver):
    """On an aisle graph's travel matrix, with capacity 2: valid, every shipment served."""
    base, _ = warehouse_problem(np.random.default_rng(7), 40, 4)
    n = base.num_tasks
    rules = Constraints(
        4, n, capacity=np.full((4, 1), 2.0), amount=np.ones((n, 1)), pair=np.arange(n) ^ 1
    )
    problem = base.with_constraints(rules)
    result = solver.solve(problem, SolveOptions())
    _check(problem, result)
    assert result.unassigned == ()


def test_a_time_limit_refines_pairs_validly(solver):
    """With a time limit the search refines a shipment problem (moves on whole pairs): the
    answer is valid, searched, and no worse than the fast path's."""
    problem = random_shipments(np.random.default_rng(8), 15, 3, 2.0)
    fast = solver.solve(problem, SolveOptions())
    result = solver.solve(problem, SolveOptions(time_limit_ms=300_000, max_iterations=10))
    _check(problem, result)
    assert result.search_stats is not None
    assert len(result.unassigned) <= len(fast.unassigned)
    if len(result.unassigned) == len(fast.unassigned):
        assert result.objective <= fast.objective + 1e-9


def test_over_capacity_and_capacity_exhausted_are_produced(solver):
    """A shipment larger than the capacity is over_capacity; one that fits alone but not with
    the kept one under a distance limit is capacity_exhausted (both nodes each)."""
    amount = np.array([[2.0], [2.0], [2.0], [2.0], [5.0], [5.0]])
    rules = Constraints(
        1,
        6,
        capacity=[[3.0]],
        amount=amount,
        pair=[1, 0, 3, 2, 5, 4],
        max_distance=[4.5],
        priority=[9, 9, 1, 1, 1, 1],
    )
    tasks = [[1.0, 0.0], [2.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.0, 0.0], [2.0, 0.0]]
    problem = Problem([[0.0, 0.0]], tasks, constraints=rules)
    result = solver.solve(problem, SolveOptions())
    _check(problem, result)
    codes = {u.task: u.code for u in result.unassigned}
    assert codes == {
        2: UnassignedCode.CAPACITY_EXHAUSTED,
        3: UnassignedCode.CAPACITY_EXHAUSTED,
        4: UnassignedCode.OVER_CAPACITY,
        5: UnassignedCode.OVER_CAPACITY,
    }
    assert result.solution.routes == ((0, 1),)


def test_empty_load_fields_answer_bit_for_bit_as_the_plain_problem(solver):
    """Load fields with no dimension and no pair: the same answer as without them."""
    problem = random_shipments(np.random.default_rng(9), 12, 3)
    plain = Problem(problem.depots, problem.tasks)
    empty = plain.with_constraints(
        Constraints(3, plain.num_tasks, capacity=np.zeros((3, 0)), pair=np.full(24, -1))
    )
    assert not empty.constraints.loaded
    a, b = solver.solve(plain, SolveOptions()), solver.solve(empty, SolveOptions())
    assert a.solution == b.solution and a.objective == b.objective


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(0, 10_000),
    st.integers(1, 12),
    st.integers(1, 4),
    st.sampled_from([0.0, 1.0, 2.0, 4.0, np.inf]),
    st.booleans(),
)
def test_random_shipments_and_capacities_always_answer_validly(
    solver, seed, count, robots, capacity, windows
):
    """Hypothesis over shipments, fleets, capacities (0 included) and windows: every answer
    passes the validator, and every shipment is served or left out whole with one code."""
    problem = random_shipments(
        np.random.default_rng(seed), count, robots, capacity, window_width=1.0 if windows else None
    )
    result = solver.solve(problem, SolveOptions())
    _check(problem, result)
    served = set(result.solution.assignment(problem.num_tasks).tolist())
    if capacity >= 1.0 and not windows:
        assert result.unassigned == () and served != {-1}
    if capacity == 0.0:
        assert {u.code for u in result.unassigned} == {UnassignedCode.OVER_CAPACITY}


def test_plain_tasks_with_deliveries_and_pickups_keep_the_capacity(solver):
    """VROOM-style plain tasks (a delivery on board from the start, a pickup to the end) and
    shipments together: the load stays within capacity at every point, start included."""
    rng = np.random.default_rng(11)
    plain, pairs, m = 12, 6, 3
    n = plain + 2 * pairs
    delivery = np.zeros((n, 2))
    pickup = np.zeros((n, 2))
    amount = np.zeros((n, 2))
    delivery[:plain] = rng.integers(0, 3, (plain, 2))
    pickup[:plain] = rng.integers(0, 3, (plain, 2))
    amount[plain:] = np.repeat(rng.integers(1, 3, (pairs, 2)), 2, axis=0)
    pair = np.full(n, -1)
    pair[plain:] = np.arange(plain, n) ^ 1
    rules = Constraints(
        m,
        n,
        capacity=np.full((m, 2), 10.0),
        delivery=delivery,
        pickup=pickup,
        amount=amount,
        pair=pair,
    )
    problem = Problem(rng.random((m, 2)), rng.random((n, 2)), constraints=rules)
    result = solver.solve(problem, SolveOptions())
    _check(problem, result)
    assert result.unassigned == ()
    for load in result.loads:
        assert (load >= 0).all() and (load <= 10.0).all()


def test_the_large_untimed_fast_path_is_the_insertion_alone(solver):
    """From 50 units without windows the fast path answers with the insertion, valid, and as
    the full set of candidates (the allocators' plans too) ranks it."""
    from service.core import Objective
    from service.heuristics import shipments
    from service.search.state import solution_rank

    problem = random_shipments(np.random.default_rng(8), 50, 5, 3.0)
    result = solver.solve(problem, SolveOptions())
    _check(problem, result)
    assert result.allocated_by == "insertion"
    objective = Objective()
    construct = shipments.construct(problem, objective)
    assert result.solution.routes == construct.routes
    sampled = solver.solve(problem, SolveOptions(samples=2))  # sampling keeps the policy
    _check(problem, sampled)
    assert solution_rank(problem, sampled.solution, objective) <= solution_rank(
        problem, construct, objective
    )


def test_small_or_timed_fast_paths_keep_the_allocators(solver):
    """Under 50 units, or with windows, the allocators' plans still compete."""
    from service.solver import _insertion_only

    small = random_shipments(np.random.default_rng(9), 20, 3, 3.0)
    timed = random_shipments(np.random.default_rng(9), 60, 5, 3.0, window_width=1.5)
    large = random_shipments(np.random.default_rng(9), 60, 5, 3.0)
    assert not _insertion_only(small, SolveOptions())
    assert not _insertion_only(timed, SolveOptions())
    assert _insertion_only(large, SolveOptions())
    assert not _insertion_only(large, SolveOptions(time_limit_ms=100))
    _check(small, solver.solve(small, SolveOptions()))


class _Recording:
    """A policy that notes every problem it is asked to allocate (to see what it is given)."""

    def __init__(self, policy):
        self.policy = policy
        self.name = policy.name
        self.reads_loads = policy.reads_loads
        self.asked: list = []

    def propose(self, problem, samples, seed):
        self.asked.append(problem)
        return self.policy.propose(problem, samples, seed)


@pytest.fixture(scope="module")
def load_reading_policy(tmp_path_factory):
    from service.policy.checkpoint import load_policy, random_checkpoint
    from service.policy.network import PolicyConfig

    directory = tmp_path_factory.mktemp("reads-loads")
    config = PolicyConfig(hidden_dim=16, num_layers=2, rounds=1, start="baseline", sector_head=True)
    random_checkpoint(directory, config, seed=2)
    return load_policy(directory)


@pytest.mark.parametrize("shipments_count", [20, 60])
def test_a_policy_that_reads_loads_gets_the_nodes_and_its_plan_competes(
    load_reading_policy, shipments_count
):
    """A policy with load inputs is given the shipment problem itself (both nodes, capacities),
    also from 50 units where a blind one is not asked at all; its plan and the insertion
    compete, the answer is valid, is the better of the two, and ``allocated_by`` names it."""
    from service.core import Objective
    from service.heuristics import shipments
    from service.routing import LKHSolver
    from service.search.state import solution_rank

    problem = random_shipments(np.random.default_rng(12), shipments_count, 4, 3.0)
    recording = _Recording(load_reading_policy)
    solver = build_solver(recording, tour_solver=LKHSolver(), refine=False)
    result = solver.solve(problem, SolveOptions())
    _check(problem, result)
    assert [p.num_tasks for p in recording.asked] == [problem.num_tasks]
    assert recording.asked[0].constraints.loaded
    objective = Objective()
    proposal = load_reading_policy.propose(problem, 0, 0)[0]
    planned = shipments.plan(problem, proposal, LKHSolver(), objective)
    construct = shipments.construct(problem, objective)
    ranks = {
        "gnpn": solution_rank(problem, planned, objective),
        "insertion": solution_rank(problem, construct, objective),
    }
    if shipments_count < 50:  # the companion's plan competes too
        assert result.allocated_by in ("gnpn", "insertion", "baseline")
    else:
        assert result.allocated_by == min(ranks, key=lambda k: ranks[k])
    assert solution_rank(problem, result.solution, objective) <= min(ranks.values())


def test_the_shipped_policy_still_sees_unit_points_or_nothing():
    """The release reads no loads: under 50 units it allocates unit points (no loads), from
    50 units it is not asked (the insertion answers alone), as before."""
    from service.factory import build_allocator
    from service.routing import LKHSolver

    recording = _Recording(build_allocator("gnpn"))
    assert not recording.reads_loads
    solver = build_solver(recording, tour_solver=LKHSolver(), refine=False)
    small = random_shipments(np.random.default_rng(9), 20, 3, 3.0)
    large = random_shipments(np.random.default_rng(9), 60, 5, 3.0)
    _check(small, solver.solve(small, SolveOptions()))
    assert [(p.num_tasks, p.constraints.loaded) for p in recording.asked] == [(20, False)]
    _check(large, solver.solve(large, SolveOptions()))
    assert len(recording.asked) == 1


def test_a_load_reading_policy_answers_validly_with_windows_a_matrix_and_samples(
    load_reading_policy,
):
    """Windows, an aisle matrix, plain deliveries beside shipments, samples: every answer
    from a load-reading policy's proposals is valid, pairs whole and loads within capacity."""
    from service.routing import LKHSolver

    solver = build_solver(load_reading_policy, tour_solver=LKHSolver(), refine=False)
    timed = random_shipments(np.random.default_rng(6), 20, 4, 2.0, window_width=1.5)
    base, _ = warehouse_problem(np.random.default_rng(7), 40, 4)
    n = base.num_tasks
    pairs = np.where(np.arange(n) < 30, np.arange(n) ^ 1, -1)
    amount = np.where(pairs[:, None] >= 0, 1.0, 0.0)
    delivery = np.where(pairs[:, None] >= 0, 0.0, 1.0)
    rules = Constraints(
        4, n, capacity=np.full((4, 1), 3.0), amount=amount, delivery=delivery, pair=pairs
    )
    aisles = base.with_constraints(rules)
    for problem, options in ((timed, SolveOptions()), (aisles, SolveOptions(samples=3))):
        result = solver.solve(problem, options)
        _check(problem, result)
        assert len(result.unassigned) < problem.num_tasks
