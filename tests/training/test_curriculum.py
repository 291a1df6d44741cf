"""The imitation curriculum: which sizes a step may draw, and batches by task budget."""

import numpy as np
import pytest

from service.core import InvalidParameterError
from service.training.curriculum import Curriculum


def test_stages_open_larger_sizes_from_their_first_step():
    """Stage (step, n) applies from that step on; before the second stage, the first's n."""
    curriculum = Curriculum(((0, 100), (500, 300), (2000, 1000)), task_budget=1000)
    assert [curriculum.largest_n(s) for s in (0, 499, 500, 1999, 2000, 10**6)] == [
        100,
        100,
        300,
        300,
        1000,
        1000,
    ]


def test_a_batch_holds_only_eligible_sizes_up_to_the_task_budget():
    """Items above the stage's n are never drawn; a batch stops once it reaches the budget."""
    sizes = np.array([50, 80, 900, 120, 60, 1000, 40, 70] * 10)
    curriculum = Curriculum(((0, 100), (10, 1000)), task_budget=300, max_instances=64)
    rng = np.random.default_rng(0)
    for step in (0, 5, 9):
        picked = curriculum.draw(rng, sizes, step)
        assert (sizes[picked] <= 100).all()
        assert sizes[picked].sum() >= 300 and sizes[picked][:-1].sum() < 300
    large = [curriculum.draw(rng, sizes, 50) for _ in range(50)]
    assert any((sizes[p] > 100).any() for p in large)
    assert all(len(set(p.tolist())) == len(p) for p in large), "no item twice in a batch"


def test_the_instance_cap_and_the_fallback_when_nothing_fits():
    """At most max_instances items; with no item small enough, the smallest one alone."""
    sizes = np.array([10] * 100)
    assert (
        len(Curriculum(((0, 50),), 10**6, max_instances=7).draw(np.random.default_rng(1), sizes, 0))
        == 7
    )
    picked = Curriculum(((0, 5),), 100).draw(np.random.default_rng(1), np.array([30, 20, 40]), 0)
    assert picked.tolist() == [1]


@pytest.mark.parametrize(
    "stages",
    [(), ((5, 100),), ((0, 100), (0, 200)), ((0, 100), (10, 0)), ((0, 100), (20, 50), (10, 60))],
)
def test_malformed_stages_are_refused(stages):
    """Empty, not starting at 0, repeated or unordered steps, or a size below 1."""
    with pytest.raises(InvalidParameterError):
        Curriculum(stages, task_budget=100)
