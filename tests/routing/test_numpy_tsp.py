"""TwoOptSolver, the pure-numpy fallback: close to LKH, a 2-opt and or-opt local optimum."""

import numpy as np
import pytest

from service.core import InvalidParameterError
from service.core.solution import tour_length
from service.routing.lkh import LKHSolver
from service.routing.numpy_tsp import TwoOptSolver, distance_matrix, nearest_neighbour_tour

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


def _closed_length(distances, tour):
    return float(distances[tour, np.roll(tour, -1)].sum())


def test_result_is_a_local_optimum():
    """Brute force over the closed tour: no 2-opt move and no single-stop move shortens it."""
    rng = np.random.default_rng(11)
    depot, stops = rng.random(2), rng.random((25, 2))
    order = TwoOptSolver().order(depot, stops)
    distances = distance_matrix(np.concatenate([depot[None], stops]))
    tour = np.concatenate([[0], order + 1])
    length = _closed_length(distances, tour)
    size = len(tour)
    for i in range(size - 1):
        for j in range(i + 2, size):
            candidate = np.concatenate([tour[: i + 1], tour[i + 1 : j + 1][::-1], tour[j + 1 :]])
            assert _closed_length(distances, candidate) >= length - 1e-12
    for position in range(1, size):
        rest = np.delete(tour, position)
        for insert in range(1, size):
            candidate = np.insert(rest, insert, tour[position])
            assert _closed_length(distances, candidate) >= length - 1e-12


def test_nearest_neighbour_hand_example():
    """From the depot, always the closest unvisited stop: 0 -> 1 -> 2 -> 3 along a line."""
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [6.0, 0.0]])
    assert nearest_neighbour_tour(distance_matrix(nodes)).tolist() == [0, 1, 2, 3]


def test_invalid_parameters_are_rejected():
    """The move bound must be positive."""
    with pytest.raises(InvalidParameterError):
        TwoOptSolver(max_moves_per_stop=0)
