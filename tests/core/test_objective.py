"""Objectives: minmax (eq. 1), minavg (eq. 2) and their weighted sum (eq. 10-11)."""

import math

import numpy as np
import pytest

from service.core import (
    DEFAULT_MAKESPAN_WEIGHT,
    InvalidParameterError,
    Objective,
    makespan,
    mean_length,
)

LENGTHS = np.array([12.0, 2.0, 0.0, 6.0])  # max 12, mean 5


def test_makespan_is_the_longest_tour():
    """Eq. 1: max over robots."""
    assert makespan(LENGTHS) == 12.0
    assert makespan(np.array([])) == 0.0


def test_mean_length_divides_by_all_robots_idle_included():
    """Eq. 2: total length / m, idle robots count."""
    assert mean_length(LENGTHS) == 5.0
    assert mean_length(np.array([])) == 0.0


@pytest.mark.parametrize(("weight", "expected"), [(1.0, 12.0), (0.0, 5.0), (0.9, 11.3), (0.5, 8.5)])
def test_weighted_objective(weight, expected):
    """Eq. 10: w * max + (1 - w) * mean."""
    assert Objective(weight)(LENGTHS) == pytest.approx(expected, rel=1e-15)


def test_default_weight_puts_makespan_first():
    """The default w1 = 0.9 follows the paper's w1 >> w2."""
    assert Objective().makespan_weight == DEFAULT_MAKESPAN_WEIGHT == 0.9


def test_batch_matches_row_by_row():
    """batch() is the objective of each row of a (batch, m) array."""
    rows = np.array([[12.0, 2.0, 0.0, 6.0], [1.0, 1.0, 1.0, 1.0], [0.0, 0.0, 0.0, 4.0]])
    objective = Objective(0.9)
    np.testing.assert_allclose(objective.batch(rows), [11.3, 1.0, 3.7])
    np.testing.assert_allclose(objective.batch(rows), [objective(r) for r in rows])


@pytest.mark.parametrize("weight", [-0.1, 1.1, math.nan, math.inf, "0.5", None])
def test_weight_outside_unit_interval_is_rejected(weight):
    """makespan_weight must be a number in [0, 1]."""
    with pytest.raises(InvalidParameterError, match="makespan_weight"):
        Objective(weight)
