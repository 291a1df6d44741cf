"""Committed work with shipments and loads: the reduced load rule is exactly the original."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core import Problem, Solution
from service.core.commitments import check_chains, keep_on_board, reduce
from service.core.constraints import Constraints
from service.core.errors import InvalidProblemError


def _problem(
    capacity: list[list[float]],
    plain: list[tuple[list[float], list[float]]],
    amounts: list[list[float]],
    seed: int = 0,
) -> Problem:
    """Plain tasks ``(delivery, pickup)`` first, then one pickup/delivery node pair per amount."""
    m, dims = len(capacity), len(capacity[0])
    n = len(plain) + 2 * len(amounts)
    delivery = np.zeros((n, dims))
    pickup = np.zeros((n, dims))
    amount = np.zeros((n, dims))
    pair = np.full(n, -1)
    for i, (drop, take) in enumerate(plain):
        delivery[i], pickup[i] = drop, take
    for s, value in enumerate(amounts):
        p = len(plain) + 2 * s
        amount[p] = amount[p + 1] = value
        pair[p], pair[p + 1] = p + 1, p
    rules = Constraints(
        m, n, capacity=capacity, delivery=delivery, pickup=pickup, amount=amount, pair=pair
    )
    rng = np.random.default_rng(seed)
    return Problem(rng.random((m, 2)), rng.random((n, 2)), constraints=rules)


@st.composite
def instances(draw: st.DrawFn) -> tuple[Problem, list[list[int]], list[int]]:
    """A random problem, a plan that keeps every pair whole and in order, and a prefix length
    per route (the committed chain)."""
    m = draw(st.integers(1, 3))
    dims = draw(st.integers(1, 2))
    amount = st.lists(st.integers(0, 3).map(float), min_size=dims, max_size=dims)
    capacity = draw(
        st.lists(
            st.lists(
                st.sampled_from([1.0, 2.0, 3.0, 4.0, 6.0, np.inf]), min_size=dims, max_size=dims
            ),
            min_size=m,
            max_size=m,
        )
    )
    plain = draw(st.lists(st.tuples(amount, amount), max_size=4))
    shipments = draw(st.lists(amount, max_size=4))
    problem = _problem(capacity, plain, shipments)
    n = problem.num_tasks
    robots = draw(st.lists(st.integers(0, m - 1), min_size=n, max_size=n))
    for s in range(len(shipments)):  # a shipment's two nodes on one robot
        p = len(plain) + 2 * s
        robots[p + 1] = robots[p]
    order = draw(st.permutations(list(range(n))))
    routes: list[list[int]] = [[] for _ in range(m)]
    for task in order:
        routes[robots[task]].append(task)
    rules = problem.constraints
    for route in routes:  # each pickup before its delivery: swap the two where needed
        for k, task in enumerate(route):
            if rules.role[task] == 2:
                j = route.index(int(rules.pair[task]))
                if j > k:
                    route[k], route[j] = route[j], route[k]
    prefixes = [draw(st.integers(0, len(route))) for route in routes]
    return problem, routes, prefixes


@settings(max_examples=300, deadline=None)
@given(instances())
def test_reduced_load_rule_equals_the_original(
    case: tuple[Problem, list[list[int]], list[int]],
) -> None:
    """A plan beginning with the chains fits the capacities in the original problem iff the
    chains alone fit and the rest of the plan fits in the reduced problem (its pinned
    deliveries, reduced capacities and start reserves); the expanded plan is the original."""
    problem, routes, prefixes = case
    chains = [route[:k] for route, k in zip(routes, prefixes)]
    full = Solution.from_lists(routes)
    original_ok = not full.load_violations(problem)
    try:
        reduced = reduce(problem, chains)
    except InvalidProblemError as exc:
        assert exc.code == "committed_over_capacity"
        assert not original_ok  # the chain alone breaks the capacity
        return
    rest = Solution.from_lists(
        [reduced.to_reduced(route[k:]) for route, k in zip(routes, prefixes)]
    )
    assert reduced.expand(rest) == full
    small = reduced.problem
    reduced_ok = not rest.load_violations(small)
    assert reduced_ok == original_ok
    # the pinned deliveries may go to their robot only
    for delivery, robot in reduced.pinned.items():
        k = reduced.to_reduced([delivery])[0]
        assert small.constraints.allowed[k].tolist() == [
            j == robot for j in range(small.num_robots)
        ]


def test_carried_tote_frees_room_for_the_next_pickup() -> None:
    """Capacity 1, a carried tote dropped in the chain, then a pickup: the reduced robot has
    room for it, but not for a plain delivery too (that was on board beside the tote)."""
    # nodes: 0 plain delivery task, 1/2 carried shipment, 3/4 a new shipment
    problem = _problem([[1.0]], [([1.0], [0.0])], [[1.0], [1.0]])
    reduced = reduce(problem, [[1, 2]])
    rules = reduced.problem.constraints
    assert rules.capacity.tolist() == [[1.0]]
    assert rules.start_reserve.tolist() == [[1.0]]
    new_pair = reduced.to_reduced([3, 4])
    assert not Solution.from_lists([new_pair]).load_violations(reduced.problem)
    plain = reduced.to_reduced([0])
    assert Solution.from_lists([plain + new_pair]).load_violations(reduced.problem)
    assert Solution.from_lists([[1, 2, 0, 3, 4]]).load_violations(problem)


def test_committed_pickup_pins_its_delivery_with_the_amount_on_board() -> None:
    """A committed pickup whose delivery is not committed: the delivery is a plain task of
    that robot only, dropping the amount that is on board from the reduced start."""
    problem = _problem([[2.0], [2.0]], [], [[2.0]])
    reduced = reduce(problem, [[0], []])
    rules = reduced.problem.constraints
    assert reduced.pinned == {1: 0}
    assert rules.delivery.tolist() == [[2.0]] and rules.pair.tolist() == [-1]
    assert rules.allowed.tolist() == [[True, False]]
    assert rules.capacity.tolist() == [[2.0], [2.0]]


@pytest.mark.parametrize(
    ("chains", "code", "field"),
    [
        ([[1]], "delivery_without_pickup", "/committed/0/0"),
        ([[1, 0]], "delivery_before_pickup", "/committed/0/0"),
        ([[0], [1]], "shipment_split", "/committed/1/0"),
        ([[0, 2]], "committed_over_capacity", "/committed/0"),
    ],
)
def test_bad_chains_are_refused_with_a_code(chains: list[list[int]], code: str, field: str) -> None:
    """Each broken chain rule is an error with its own code at its pointer."""
    problem = _problem([[2.0], [2.0]], [], [[2.0], [1.0]])
    while len(chains) < 2:
        chains.append([])
    with pytest.raises(InvalidProblemError) as caught:
        check_chains(problem, chains)
    assert (caught.value.code, caught.value.field) == (code, field)


def test_keep_on_board_turns_the_shipment_into_a_plain_pickup() -> None:
    """A delivery that cannot be planned: its pickup loads the amount for good, the delivery
    node carries nothing and is no longer paired."""
    problem = _problem([[3.0]], [], [[2.0]])
    kept = keep_on_board(problem, [1]).constraints
    assert kept.pair.tolist() == [-1, -1]
    assert kept.pickup.tolist() == [[2.0], [0.0]] and not kept.amount.any()
    assert not Solution.from_lists([[0]]).load_violations(keep_on_board(problem, [1]))
