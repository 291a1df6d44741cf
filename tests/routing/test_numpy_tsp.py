"""TwoOptSolver, the pure-numpy fallback: close to LKH, a 2-opt and or-opt local optimum."""

import numpy as np
import pytest

from service.core import InvalidParameterError
from service.core.solution import tour_length
from service.routing.lkh import LKHSolver
from service.routing.numpy_tsp import (
    TwoOptSolver,
    apply_or_opt,
    best_or_opt_move,
    best_two_opt_move,
    distance_matrix,
    nearest_neighbour_tour,
    tour_cost,
)

from .exact import held_karp_length


def test_near_exact_on_small_tours():
    """On tours of up to 10 nodes it is optimal in most cases and never more than 5 % off."""
    rng = np.random.default_rng(2024)
    ratios = []
    for k in [7, 8, 9] * 10:
        depot, stops = rng.random(2), rng.random((k, 2))
        length = tour_length(depot, stops[TwoOptSolver().order(depot, stops)])
        ratios.append(length / held_karp_length(depot, stops))
    ratios = np.array(ratios)
    assert ratios.min() >= 1 - 1e-12
    assert ratios.max() <= 1.05
    assert np.mean(ratios <= 1 + 1e-9) >= 0.8


def test_within_a_few_percent_of_lkh_on_50_stop_tours():
    """Random 50-stop tours: the mean length is within 3 % of LKH's."""
    rng = np.random.default_rng(50)
    tours = [(rng.random(2), rng.random((50, 2))) for _ in range(10)]
    ours = np.mean([tour_length(d, s[TwoOptSolver().order(d, s)]) for d, s in tours])
    lkh = np.mean([tour_length(d, s[LKHSolver().order(d, s)]) for d, s in tours])
    assert lkh <= ours <= 1.03 * lkh


def test_result_is_a_local_optimum():
    """No improving 2-opt or or-opt move remains in the returned tour."""
    rng = np.random.default_rng(11)
    depot, stops = rng.random(2), rng.random((40, 2))
    order = TwoOptSolver().order(depot, stops)
    distances = distance_matrix(np.concatenate([depot[None], stops]))
    tour = np.concatenate([[0], order + 1])
    tolerance = 1e-12 * tour_cost(distances, tour)
    assert best_two_opt_move(distances, tour)[0] >= -tolerance
    assert best_or_opt_move(distances, tour, 3)[0] >= -tolerance


def test_nearest_neighbour_hand_example():
    """From the depot, always the closest unvisited stop: 0 -> 1 -> 2 -> 3 along a line."""
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [6.0, 0.0]])
    assert nearest_neighbour_tour(distance_matrix(nodes)).tolist() == [0, 1, 2, 3]


def test_two_opt_move_removes_a_crossing():
    """A tour crossing itself: the best 2-opt move gains exactly the crossing's excess."""
    nodes = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]])  # 0-1-2-3 crosses
    distances = distance_matrix(nodes)
    tour = np.arange(4)
    gain, i, j = best_two_opt_move(distances, tour)
    assert gain == pytest.approx(4.0 - (2 + 2 * np.sqrt(2)))
    tour[i + 1 : j + 1] = tour[i + 1 : j + 1][::-1].copy()
    assert tour_cost(distances, tour) == pytest.approx(4.0)
    assert tour[0] == 0


def test_or_opt_move_reinserts_a_stop():
    """A stop visited out of place is moved back onto the rectangle by one or-opt move."""
    # A 2 x 1 rectangle whose perimeter (6) is the optimum; (1, 0) is visited between (1, 1)
    # and (0, 1), a detour of sqrt(2).
    nodes = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
    distances = distance_matrix(nodes)
    tour = np.arange(6)
    assert tour_cost(distances, tour) == pytest.approx(6.0 + np.sqrt(2))
    gain, start, length, edge, is_reversed = best_or_opt_move(distances, tour, 3)
    assert gain == pytest.approx(-np.sqrt(2))
    moved = apply_or_opt(tour, start, length, edge, is_reversed)
    assert tour_cost(distances, moved) == pytest.approx(6.0)
    assert moved[0] == 0 and sorted(moved.tolist()) == list(range(6))


def test_invalid_parameters_are_rejected():
    """Segment length and the move bound must be positive."""
    with pytest.raises(InvalidParameterError):
        TwoOptSolver(max_segment=0)
    with pytest.raises(InvalidParameterError):
        TwoOptSolver(max_moves_per_stop=0)
