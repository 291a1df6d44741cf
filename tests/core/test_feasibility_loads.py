"""Why a shipment or a loaded task is left out: over_capacity and capacity_exhausted, one code
for both nodes of a pair."""

import numpy as np

from service.core import Constraints, Problem, Solution
from service.core.feasibility import UnassignedCode, unassigned_reasons, violations


def _problem(capacity, amounts, **kwargs):
    """One robot at the origin; shipment s: pickup node 2s at (1, 0), delivery 2s + 1 at (2, 0)."""
    count = len(amounts)
    n = 2 * count
    amount = np.repeat(np.asarray(amounts, dtype=float)[:, None], 2, axis=0)
    pair = np.arange(n) ^ 1
    tasks = [[1.0 + (k % 2), 0.0] for k in range(n)]
    rules = Constraints(1, n, capacity=[[capacity]], amount=amount, pair=pair, **kwargs)
    return Problem([[0.0, 0.0]], tasks, constraints=rules)


def test_a_shipment_larger_than_every_capacity_is_over_capacity_on_both_nodes():
    """Amount 5 against capacity 3: over_capacity, on the pickup and on the delivery."""
    problem = _problem(3.0, [5.0])
    reasons = unassigned_reasons(problem, np.array([0, 1]))
    assert [r.code for r in reasons] == [UnassignedCode.OVER_CAPACITY] * 2


def test_a_plain_delivery_larger_than_the_capacity_is_over_capacity():
    """A plain task whose delivery exceeds the capacity cannot go anywhere."""
    rules = Constraints(1, 1, capacity=[[2.0]], delivery=[[3.0]])
    problem = Problem([[0.0, 0.0]], [[1.0, 1.0]], constraints=rules)
    assert unassigned_reasons(problem, np.array([0]))[0].code is UnassignedCode.OVER_CAPACITY


def test_room_used_up_by_a_kept_shipment_is_capacity_exhausted_on_both_nodes():
    """Two shipments of 2 under a capacity of 3 with a distance limit that allows one trip:
    the second fits alone, so it is capacity_exhausted, both of its nodes."""
    problem = _problem(3.0, [2.0, 2.0], max_distance=[4.5])
    kept = Solution.from_lists([[0, 1]])
    assert violations(problem, kept) == []
    both = Solution.from_lists([[0, 2, 1, 3]])
    assert any("capacity" in line for line in violations(problem, both))
    reasons = unassigned_reasons(problem, kept.unassigned(problem.num_tasks))
    assert [(r.task, r.code) for r in reasons] == [
        (2, UnassignedCode.CAPACITY_EXHAUSTED),
        (3, UnassignedCode.CAPACITY_EXHAUSTED),
    ]


def test_a_pair_that_fits_node_by_node_but_not_together_is_unreachable():
    """Each node alone is within the distance limit, pickup then delivery is not."""
    rules = Constraints(
        1, 2, capacity=[[1.0]], amount=[[1.0], [1.0]], pair=[1, 0], max_distance=[4.5]
    )
    problem = Problem([[0.0, 0.0]], [[0.0, 2.0], [2.0, 0.0]], constraints=rules)
    reasons = unassigned_reasons(problem, np.array([0, 1]))
    assert [r.code for r in reasons] == [UnassignedCode.UNREACHABLE] * 2
