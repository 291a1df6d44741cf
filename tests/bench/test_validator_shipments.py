"""The independent validator recomputes loads, pairing and precedence from the raw request body:
hand-made valid answers pass with the loads worked out by hand, each broken rule is named."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.bench.validator import check_shipments, request_steps


def _request(capacity=(2,)):
    """Two robots of capacity ``capacity``; shipments a (1 tote) and b (2 totes); one plain
    task t that drops 1 tote (loaded at the start) and picks 1 up (kept to the end)."""
    robots = [{"id": "r0", "depot": [0.0, 0.0]}, {"id": "r1", "depot": [0.0, 0.0]}]
    if capacity is not None:
        for robot in robots:
            robot["capacity"] = list(capacity)
    return {
        "robots": robots,
        "tasks": [{"id": "t", "location": [1.0, 0.0], "delivery": [1], "pickup": [1]}],
        "shipments": [
            {
                "id": "a",
                "amount": [1],
                "pickup": {"location": [2.0, 0.0]},
                "delivery": {"location": [3.0, 0.0]},
            },
            {
                "id": "b",
                "amount": [2],
                "pickup": {"location": [0.0, 2.0]},
                "delivery": {"location": [0.0, 3.0]},
            },
        ],
    }


def _steps(*routes):
    return [[{"type": kind, "id": ident} for kind, ident in route] for route in routes]


def test_a_valid_answer_passes_with_the_loads_worked_out_by_hand():
    """r0: start with t's 1 tote, t (-1 +1), a up (+1), a down (-1): 1, 1, 2, 1; r1 carries b:
    0, 2, 0. Both within capacity 2."""
    verdict = check_shipments(
        _request(),
        _steps(
            [("task", "t"), ("pickup", "a"), ("delivery", "a")],
            [("pickup", "b"), ("delivery", "b")],
        ),
    )
    assert verdict.passed, verdict.violations
    assert verdict.loads == (((1.0,), (1.0,), (2.0,), (1.0,)), ((0.0,), (2.0,), (0.0,)))


def test_over_capacity_after_a_pickup_is_named():
    """b (2 totes) picked up while a (1) is on board: 3 > 2."""
    verdict = check_shipments(
        _request(),
        _steps(
            [("pickup", "a"), ("pickup", "b"), ("delivery", "a"), ("delivery", "b")],
            [("task", "t")],
        ),
    )
    assert verdict.violations == (
        "robot 0 after stop 1 (pickup 'b'): load 3 > capacity 2 in dimension 0",
    )


def test_the_start_load_counts_the_plain_tasks_deliveries():
    """Capacity 0: t's delivery does not fit on board at the start."""
    verdict = check_shipments(
        _request(capacity=(0,)), _steps([("task", "t")], []), require_all=False
    )
    assert "robot 0 at its start: load 1 > capacity 0 in dimension 0" in verdict.violations


def test_a_delivery_before_its_pickup_is_refused():
    """b dropped before it is loaded: precedence, and the load goes below 0 on the way."""
    verdict = check_shipments(
        _request(),
        _steps(
            [("task", "t"), ("pickup", "a"), ("delivery", "a")],
            [("delivery", "b"), ("pickup", "b")],
        ),
    )
    assert verdict.violations == (
        "robot 1 after stop 0 (delivery 'b'): load -2 < 0 in dimension 0",
        "shipment 'b': delivered before it is picked up (robot 1)",
    )


def test_a_shipment_split_over_two_routes_is_refused():
    """a picked up by r0 and dropped by r1."""
    verdict = check_shipments(
        _request(capacity=None),
        _steps(
            [("task", "t"), ("pickup", "a"), ("pickup", "b"), ("delivery", "b")],
            [("delivery", "a")],
        ),
    )
    assert "shipment 'a': pickup on robot 0, delivery on robot 1" in verdict.violations


def test_a_half_shipment_is_refused_even_when_unassigned_shipments_are_allowed():
    """Only b's pickup served: a half shipment (a missing entirely is fine here)."""
    verdict = check_shipments(_request(), _steps([("pickup", "b")], []), require_all=False)
    assert verdict.violations == ("half shipment 'b': only its pickup is served",)


def test_unserved_shipments_and_tasks_are_named_when_all_are_required():
    """Only a served: b and t are missing."""
    verdict = check_shipments(_request(), _steps([("pickup", "a"), ("delivery", "a")], []))
    assert verdict.violations == (
        "shipment 'b' is not served",
        "1 tasks are not served: ['t']",
    )


def test_unknown_ids_stops_served_twice_and_route_count():
    """A stop of an unknown shipment, a task served twice, and the wrong number of routes."""
    request = _request(capacity=None)
    twice = check_shipments(
        request,
        _steps(
            [("task", "t"), ("pickup", "zz"), ("pickup", "a"), ("delivery", "a")],
            [("task", "t"), ("pickup", "b"), ("delivery", "b")],
        ),
    )
    assert twice.violations == (
        "robot 0 stop 1: unknown pickup 'zz'",
        "task 't' served twice (robots 0 and 1)",
    )
    assert check_shipments(request, _steps([])).violations == ("1 routes for 2 robots",)


def test_a_claimed_load_is_checked_against_the_recomputed_one():
    """b's pickup claims 1 tote on board; it is 2."""
    steps = _steps(
        [("task", "t"), ("pickup", "a"), ("delivery", "a")], [("pickup", "b"), ("delivery", "b")]
    )
    steps[1][0]["load"] = [1]
    steps[0][0]["load"] = [1]  # right
    verdict = check_shipments(_request(), steps)
    assert verdict.violations == ("robot 1 stop 0: claimed load [1], recomputed [2.0]",)


def test_unlimited_robots_accept_any_load():
    """No capacity anywhere: a and b on board together pass."""
    verdict = check_shipments(
        _request(capacity=None),
        _steps(
            [("task", "t"), ("pickup", "a"), ("pickup", "b"), ("delivery", "b"), ("delivery", "a")],
            [],
        ),
    )
    assert verdict.passed, verdict.violations
    assert verdict.loads[0][-1] == pytest.approx((1.0,))


def test_node_routes_map_to_steps_in_the_api_layout():
    """Node 0 is the task, 1 / 2 a's pickup / drop, 3 / 4 b's."""
    steps = request_steps(_request(), [[0, 1, 2], [3, 4]])
    assert steps == _steps(
        [("task", "t"), ("pickup", "a"), ("delivery", "a")], [("pickup", "b"), ("delivery", "b")]
    )
    assert check_shipments(_request(), request_steps(_request(), [[0, 2, 1], [3, 4]])).violations


@st.composite
def _fleets(draw):
    """A request with 1-4 robots of one capacity (None: unlimited), 1-8 shipments of 0-3
    totes each (every one fits a robot alone), and each shipment's robot."""
    robots = draw(st.integers(1, 4))
    capacity = draw(st.one_of(st.none(), st.integers(3, 6)))
    amounts = draw(st.lists(st.integers(0, 3), min_size=1, max_size=8))
    body = {
        "robots": [
            {"id": f"r{j}", "depot": [0.0, 0.0]}
            | ({} if capacity is None else {"capacity": [capacity]})
            for j in range(robots)
        ],
        "tasks": [],
        "shipments": [
            {
                "id": f"s{s}",
                "amount": [a],
                "pickup": {"location": [1.0, float(s)]},
                "delivery": {"location": [2.0, float(s)]},
            }
            for s, a in enumerate(amounts)
        ],
    }
    owner = draw(st.lists(st.integers(0, robots - 1), min_size=len(amounts), max_size=len(amounts)))
    return body, capacity, amounts, owner


def _one_at_a_time(owner, robots):
    routes = [[] for _ in range(robots)]
    for s, robot in enumerate(owner):
        routes[robot] += [("pickup", f"s{s}"), ("delivery", f"s{s}")]
    return routes


@settings(max_examples=60, deadline=None)
@given(_fleets(), st.data())
def test_random_fleets_one_at_a_time_passes_and_each_mutation_is_named(fleet, data):
    """Serving each shipment alone (pickup, drop) always passes and ends empty; all pickups
    before all drops passes iff every robot's totes fit at once; swapping a pickup with its drop,
    moving a drop to another robot and dropping a drop are each refused."""
    body, capacity, amounts, owner = fleet
    robots = len(body["robots"])
    plain = _one_at_a_time(owner, robots)
    verdict = check_shipments(body, _steps(*plain))
    assert verdict.passed, verdict.violations
    assert all(route[-1] == (0.0,) for route in verdict.loads)

    batched = [
        [step for step in route if step[0] == "pickup"]
        + [step for step in route if step[0] == "delivery"]
        for route in plain
    ]
    carried = [sum(a for a, r in zip(amounts, owner) if r == j) for j in range(robots)]
    fits = capacity is None or max(carried) <= capacity
    assert check_shipments(body, _steps(*batched)).passed == fits

    s = data.draw(st.integers(0, len(amounts) - 1))
    robot = owner[s]
    swapped = [list(route) for route in plain]
    k = swapped[robot].index(("pickup", f"s{s}"))
    swapped[robot][k], swapped[robot][k + 1] = swapped[robot][k + 1], swapped[robot][k]
    assert f"shipment 's{s}': delivered before it is picked up (robot {robot})" in (
        check_shipments(body, _steps(*swapped)).violations
    )
    dropped = [list(route) for route in plain]
    dropped[robot].remove(("delivery", f"s{s}"))
    assert f"half shipment 's{s}': only its pickup is served" in (
        check_shipments(body, _steps(*dropped), require_all=False).violations
    )
    if robots > 1:
        other = (robot + 1) % robots
        moved = [list(route) for route in plain]
        moved[robot].remove(("delivery", f"s{s}"))
        moved[other].append(("delivery", f"s{s}"))
        assert f"shipment 's{s}': pickup on robot {robot}, delivery on robot {other}" in (
            check_shipments(body, _steps(*moved)).violations
        )


def test_a_carried_shipment_is_on_board_from_the_start_and_only_delivered():
    """r1 carries b (picked up before the plan): 2 totes at its start, its drop alone is a
    valid step; serving its pickup again, or a drop without it carried, is named."""
    request = _request()
    request["robots"][1]["carrying"] = ["b"]
    steps = _steps([("task", "t"), ("pickup", "a"), ("delivery", "a")], [("delivery", "b")])
    verdict = check_shipments(request, steps)
    assert verdict.passed, verdict.violations
    assert verdict.loads[1] == ((2.0,), (0.0,))
    again = check_shipments(request, _steps([("task", "t")], [("pickup", "b"), ("delivery", "b")]))
    assert any("'b' served twice" in v for v in again.violations), again.violations
    del request["robots"][1]["carrying"]
    alone = check_shipments(request, steps)
    assert any("half shipment 'b'" in v for v in alone.violations), alone.violations
