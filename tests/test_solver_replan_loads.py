"""The solver re-planning a delivery fleet: committed pickups and deliveries stay first, pinned
deliveries stay on their robot, and every answer is valid in the original problem."""

import numpy as np
import pytest

from service.bench.validator import check
from service.core import Constraints, Problem
from service.core.commitments import keep_on_board
from service.core.feasibility import violations
from service.core.generators import random_shipments
from service.factory import build_solver
from service.solver import SolveOptions


@pytest.fixture(scope="module")
def solver():
    return build_solver("gnpn")


def _chains(problem: Problem, robots: int, seed: int) -> tuple[tuple[int, ...], ...]:
    """Per robot one committed pickup (its delivery left to plan) and, on robot 0, a whole
    shipment before it."""
    rules = problem.constraints
    pickups = np.flatnonzero(rules.role == 1)
    rng = np.random.default_rng(seed)
    chosen = rng.choice(pickups, size=robots + 1, replace=False).tolist()
    first = (chosen[0], int(rules.pair[chosen[0]]))
    return tuple(((*first, chosen[1]) if j == 0 else (chosen[j + 1],)) for j in range(robots))


def _assert_valid(problem, result, committed):
    result.solution.validate(problem, allow_unassigned=True)
    assert violations(problem, result.solution) == []
    assert check(problem, result.solution, require_all=False).violations == ()
    for route, chain in zip(result.solution.routes, committed):
        assert route[: len(chain)] == chain
    rules = problem.constraints
    for j, chain in enumerate(committed):
        for task in chain:
            other = int(rules.pair[task])
            if rules.role[task] == 1 and other not in chain:  # pinned to this robot
                assert other in result.solution.routes[j]


@pytest.mark.parametrize("capacity", [1.0, 2.0, np.inf])
@pytest.mark.parametrize("refine", [False, True])
def test_committed_pickups_keep_their_deliveries_on_their_robot(solver, capacity, refine):
    """20 shipments, 3 robots, capacity 1, 2 and unlimited: each robot's committed pickup is
    delivered later on its own route; the plan is valid in the original problem, fast path
    and search alike."""
    problem = random_shipments(np.random.default_rng(11), 20, 3, capacity)
    committed = _chains(problem, 3, seed=3)
    options = SolveOptions(committed=committed)
    if refine:
        options = SolveOptions(committed=committed, time_limit_ms=300_000, max_iterations=20)
    result = solver.solve(problem, options)
    _assert_valid(problem, result, committed)
    assert result.unassigned == ()


def test_plain_deliveries_respect_what_the_chain_carried(solver):
    """Capacity 1: robot 0 carries a tote (a pickup at its start, then its drop committed),
    and two plain tasks deliver a tote loaded at the start: neither can be on robot 0, whose
    tote took the room at the start (the start reserve), so both go to robot 1."""
    # nodes: 0, 1 plain tasks delivering one tote; 2/3 the carried shipment
    tasks = [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.2, 0.0]]
    rules = Constraints(
        2,
        4,
        capacity=[[1.0], [2.0]],
        delivery=[[1.0], [1.0], [0.0], [0.0]],
        amount=[[0.0], [0.0], [1.0], [1.0]],
        pair=[-1, -1, 3, 2],
    )
    problem = Problem([[0.0, 0.0], [5.0, 5.0]], tasks, constraints=rules)
    committed = ((2, 3), ())
    for options in (
        SolveOptions(committed=committed),
        SolveOptions(committed=committed, time_limit_ms=300_000, max_iterations=20),
    ):
        result = solver.solve(problem, options)
        _assert_valid(problem, result, committed)
        assert result.solution.routes[0] == (2, 3)
        assert sorted(result.solution.routes[1]) == [0, 1]


def test_a_pinned_delivery_that_cannot_be_served_stays_on_board(solver):
    """A committed pickup whose delivery's window has closed by the time the robot could get
    there: the delivery is unassigned, the amount stays on board to the route's end, and the
    rest is planned around it (another shipment fits beside it only up to the capacity)."""
    tasks = [[1.0, 0.0], [9.0, 0.0], [0.0, 1.0], [0.0, 2.0]]
    rules = Constraints(
        1,
        4,
        capacity=[[2.0]],
        amount=[[1.0], [1.0], [1.0], [1.0]],
        pair=[1, 0, 3, 2],
        time_windows=[[], [[0.0, 2.0]], [], []],
    )
    problem = Problem([[0.0, 0.0]], tasks, constraints=rules)
    result = solver.solve(problem, SolveOptions(committed=((0,),)))
    assert [u.task for u in result.unassigned] == [1]
    assert result.solution.routes[0] == (0, 2, 3)
    assert [float(v) for v in result.loads[0][:, 0]] == [0.0, 1.0, 2.0, 1.0]


def _live_delivery_fleet(seed: int, windows: bool) -> tuple[Problem, tuple[tuple[int, ...], ...]]:
    """3 robots of capacity 2 (one dimension), 6 plain tasks (half deliver a tote loaded at
    the start), 8 shipments of 1 or 2 totes (with windows: a wide one on each drop). Robot j
    carries shipment j (its pickup at the robot's start, as the API places it) and robot 0
    has committed that shipment's drop and the pickup of shipment 3."""
    rng = np.random.default_rng(seed)
    m, plain, count = 3, 6, 8
    depots = rng.random((m, 2))
    n = plain + 2 * count
    tasks = rng.random((n, 2))
    delivery = np.zeros((n, 1))
    delivery[:plain:2] = 1.0
    amount = np.zeros((n, 1))
    pair = np.full(n, -1)
    time_windows: list[list[list[float]]] | None = [[] for _ in range(n)] if windows else None
    for s in range(count):
        p = plain + 2 * s
        amount[p] = amount[p + 1] = 1.0 + (s % 2) * (s >= m)
        pair[p], pair[p + 1] = p + 1, p
        if time_windows is not None:
            opens = float(rng.uniform(0.0, 1.0))
            time_windows[p + 1] = [[opens, opens + 2.5]]
    for j in range(m):  # the carried shipments' pickups at their robot's start
        tasks[plain + 2 * j] = depots[j]
    rules = Constraints(
        m,
        n,
        capacity=np.full((m, 1), 2.0),
        delivery=delivery,
        amount=amount,
        pair=pair,
        time_windows=time_windows,
    )
    carried = [plain + 2 * j for j in range(m)]
    committed = ((carried[0], carried[0] + 1, plain + 6), (carried[1],), (carried[2],))
    return Problem(depots, tasks, constraints=rules), committed


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("windows", [False, True])
def test_random_live_delivery_fleets_are_answered_validly(solver, seed, windows):
    """Random fleets carrying goods, with plain deliveries beside committed work, windows or
    none: fast path and search (fixed iterations) answer plans valid in the original problem
    (core validation and the independent validator), chains first, pinned drops on their
    robot or, when they cannot be served, unassigned with the goods kept on board."""
    problem, committed = _live_delivery_fleet(seed, windows)
    for options in (
        SolveOptions(committed=committed),
        SolveOptions(committed=committed, time_limit_ms=300_000, max_iterations=15),
    ):
        result = solver.solve(problem, options)
        left = {u.task for u in result.unassigned}
        rules = problem.constraints
        for route, chain in zip(result.solution.routes, committed):
            assert route[: len(chain)] == chain
        for j, chain in enumerate(committed):
            for task in chain:
                other = int(rules.pair[task])
                if rules.role[task] == 1 and other not in chain:
                    assert other in result.solution.routes[j] or other in left
        kept = [t for t in left if rules.role[t] == 2 and int(rules.pair[t]) in sum(committed, ())]
        answered = keep_on_board(problem, kept)
        result.solution.validate(answered, allow_unassigned=True)
        assert violations(answered, result.solution) == []
        assert check(answered, result.solution, require_all=False).violations == ()
        if not windows:  # each drop fits alone and goes first: none is left on board
            assert kept == []


def test_the_search_keeps_the_room_a_committed_drop_needs_at_the_start(solver):
    """Robots that carry a tote and have committed its drop keep room for it at their start;
    the search reads that reserve in every move, so its plan (no repair after it) is valid in
    the original problem and no worse than the fast path's."""
    rng = np.random.default_rng(21)
    robots, plain, count = 4, 8, 12
    n = plain + 2 * count
    depots, tasks = rng.random((robots, 2)), rng.random((n, 2))
    pickups = plain + 2 * np.arange(count)
    tasks[pickups[:robots]] = depots
    pair = np.full(n, -1)
    pair[pickups], pair[pickups + 1] = pickups + 1, pickups
    amount = np.zeros((n, 1))
    amount[plain:] = 1.0
    delivery = np.zeros((n, 1))
    delivery[:plain] = 1.0
    rules = Constraints(
        robots, n, capacity=np.full((robots, 1), 2.0), delivery=delivery, amount=amount, pair=pair
    )
    problem = Problem(depots, tasks, constraints=rules)
    committed = tuple((int(p), int(p) + 1) for p in pickups[:robots])
    fast = solver.solve(problem, SolveOptions(committed=committed))
    refined = solver.solve(
        problem, SolveOptions(committed=committed, time_limit_ms=300_000, max_iterations=20)
    )
    for result in (fast, refined):
        _assert_valid(problem, result, committed)
        # each robot's start holds the room of its dropped tote: one plain delivery at most
        for route in result.solution.routes:
            assert sum(1 for t in route if t < plain) <= 1
    assert (len(refined.unassigned), refined.objective) <= (len(fast.unassigned), fast.objective)
