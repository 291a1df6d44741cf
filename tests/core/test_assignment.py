"""The Hungarian method: an optimal matching of robots, checked against brute force."""

import itertools

import numpy as np
import pytest

from service.core.assignment import linear_assignment


@pytest.mark.parametrize("size", [1, 2, 3, 4, 5, 6])
def test_matching_is_optimal_against_every_permutation(size):
    """Random real and integer (tie-heavy) costs: the matching's cost is the brute-force minimum."""
    rng = np.random.default_rng(size)
    for trial in range(40):
        cost = (
            rng.integers(0, 5, (size, size)).astype(float)
            if trial % 2
            else rng.random((size, size))
        )
        columns = linear_assignment(cost)
        assert sorted(columns.tolist()) == list(range(size))
        best = min(
            cost[np.arange(size), list(p)].sum() for p in itertools.permutations(range(size))
        )
        assert cost[np.arange(size), columns].sum() == pytest.approx(best, abs=1e-12)


def test_a_permuted_identity_is_undone_exactly():
    """Cost 0 on a hidden permutation and 1 elsewhere: that permutation is the only optimum."""
    hidden = np.array([3, 0, 4, 1, 2])
    cost = np.ones((5, 5))
    cost[np.arange(5), hidden] = 0.0
    np.testing.assert_array_equal(linear_assignment(cost), hidden)


def test_non_square_or_non_finite_costs_are_refused():
    """The matching is only defined on a square matrix of finite costs."""
    with pytest.raises(ValueError, match="square"):
        linear_assignment(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="finite"):
        linear_assignment(np.array([[0.0, np.inf], [1.0, 0.0]]))
