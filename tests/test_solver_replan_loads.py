"""The solver re-planning a delivery fleet: committed pickups and deliveries stay first, pinned
deliveries stay on their robot, and every answer is valid in the original problem."""

import numpy as np
import pytest

from service.bench.validator import check
from service.core import Constraints, Problem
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
    assert check(problem, result.solution).violations == ()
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
