"""Constraints with loads and shipments: capacity, delivery, pickup, amount and pair."""

import numpy as np
import pytest

from service.core.constraints import Constraints
from service.core.errors import InvalidProblemError

INF = float("inf")


def _shipments(**kwargs):
    """Two robots, one plain task (0) and one shipment (pickup 1, delivery 2), one dimension."""
    values = {
        "capacity": [[3.0], [INF]],
        "delivery": [[1.0], [0.0], [0.0]],
        "pickup": [[0.0], [0.0], [0.0]],
        "amount": [[0.0], [2.0], [2.0]],
        "pair": [-1, 2, 1],
    }
    values.update(kwargs)
    return Constraints(2, 3, **values)


def test_absent_loads_keep_the_plain_problem():
    """No load field: D = 0, every task plain, nothing loaded, trivial as before."""
    rules = Constraints(2, 3)
    assert rules.num_dimensions == 0
    assert rules.capacity.shape == (2, 0) and rules.delivery.shape == (3, 0)
    assert rules.pickup.shape == (3, 0) and rules.amount.shape == (3, 0)
    assert rules.pair.tolist() == [-1, -1, -1] and rules.role.tolist() == [0, 0, 0]
    assert not rules.has_loads and not rules.has_pairs and not rules.loaded
    assert rules.trivial and not rules.constrained


def test_a_shipment_pair_has_its_roles_and_constrains_the_problem():
    """The pair's lower index is the pickup, the higher the delivery; loads and pairs count."""
    rules = _shipments()
    assert rules.num_dimensions == 1
    assert rules.role.tolist() == [0, 1, 2]
    assert rules.role.dtype == np.int8 and rules.pair.dtype == np.int64
    assert rules.has_loads and rules.has_pairs and rules.loaded
    assert rules.constrained and not rules.trivial
    for array in (rules.capacity, rules.delivery, rules.pickup, rules.amount, rules.pair):
        assert not array.flags.writeable


def test_pairs_without_binding_capacity_are_pairs_but_not_loads():
    """Unlimited capacity: amounts cannot bind (no loads), the pair still constrains order."""
    rules = _shipments(capacity=[[INF], [INF]])
    assert not rules.has_loads and rules.has_pairs and rules.constrained


def test_amounts_without_capacity_are_unlimited():
    """Amounts alone set D; the capacity defaults to unlimited in every dimension."""
    rules = Constraints(2, 2, delivery=[[1.0, 2.0], [0.0, 5.0]])
    assert rules.num_dimensions == 2
    assert np.isinf(rules.capacity).all() and rules.capacity.shape == (2, 2)
    assert not rules.has_loads and not rules.loaded and rules.trivial


def test_capacity_with_plain_deliveries_is_loads_without_pairs():
    """A finite capacity and a task delivery: loads, no pairs."""
    rules = Constraints(1, 2, capacity=[[2.0]], pickup=[[1.0], [0.0]])
    assert rules.has_loads and not rules.has_pairs and rules.constrained


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"capacity": [[3.0], [-1.0]]}, "/capacity/1/0"),
        ({"capacity": [[3.0], [float("nan")]]}, "/capacity/1/0"),
        ({"delivery": [[-1.0], [0.0], [0.0]]}, "/delivery/0/0"),
        ({"amount": [[0.0], [INF], [INF]]}, "/amount/1/0"),
        ({"amount": [[0.0], [2.0, 1.0], [2.0]]}, "/amount/1"),
        ({"amount": [[0.0, 0.0], [2.0, 0.0], [2.0, 0.0]]}, "/amount"),
        ({"capacity": [[3.0]]}, "/capacity"),
        ({"pair": [-1, 2]}, "/pair"),
        ({"pair": [-1.0, 2.0, 1.0]}, "/pair"),
        ({"pair": [-1, 1, 1]}, "/pair/1"),
        ({"pair": [-1, 2, 0]}, "/pair/1"),
        ({"pair": [-2, 2, 1]}, "/pair/0"),
        ({"pair": [-1, 3, 1]}, "/pair/1"),
        ({"amount": [[1.0], [2.0], [2.0]]}, "/amount/0"),
        ({"amount": [[0.0], [2.0], [1.0]]}, "/amount/1"),
        ({"delivery": [[1.0], [1.0], [0.0]]}, "/delivery/1"),
        ({"pickup": [[0.0], [0.0], [1.0]]}, "/pickup/2"),
        ({"priority": [0, 5, 6]}, "/priority/1"),
        (
            {"robot_skills": [[True], [True]], "task_skills": [[False], [True], [False]]},
            "/task_skills/1",
        ),
    ],
)
def test_each_bad_load_or_pair_is_refused_with_its_pointer(changes, field):
    """Negative or non-finite amounts, dimension counts that differ, a non-symmetric pair, a
    shipment whose nodes disagree: refused, the pointer names the value."""
    with pytest.raises(InvalidProblemError) as caught:
        _shipments(**changes)
    assert caught.value.field == field


def test_scaling_and_replacing_keep_loads_and_pairs():
    """scaled() and replaced() carry the load fields over unchanged (amounts do not scale)."""
    rules = _shipments(service_time=[1.0, 2.0, 3.0])
    for copy in (rules.scaled(10.0), rules.replaced(speed=[2.0, 1.0])):
        for name in ("capacity", "delivery", "pickup", "amount", "pair"):
            assert np.array_equal(getattr(copy, name), getattr(rules, name)), name
        assert copy.role.tolist() == [0, 1, 2]
    assert rules.scaled(10.0).service_time.tolist() == [10.0, 20.0, 30.0]


def test_no_tasks_with_a_capacity():
    """Zero tasks: the capacity alone sets D, the task arrays are empty (0, D)."""
    rules = Constraints(2, 0, capacity=[[1.0, 2.0], [3.0, 4.0]], pair=[])
    assert rules.num_dimensions == 2 and rules.delivery.shape == (0, 2)
    assert not rules.loaded
