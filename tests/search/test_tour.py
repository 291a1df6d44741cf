"""Intra-route 2-opt / or-opt: same stops, fixed ends, never longer, a true local optimum."""

import itertools

import numpy as np
import pytest

from service.core import random_problem
from service.search import tour
from service.search.state import Geometry


def path_length(geometry, path):
    return float(geometry.distance(path[:-1], path[1:]).sum())


def two_opt_improvement_left(geometry, path):
    """The best 2-opt gain left on the path (brute force), positive if one exists."""
    best = 0.0
    for i, j in itertools.combinations(range(len(path) - 1), 2):
        if j < i + 2:
            continue
        old = geometry.distance(path[i], path[i + 1]) + geometry.distance(path[j], path[j + 1])
        new = geometry.distance(path[i], path[j]) + geometry.distance(path[i + 1], path[j + 1])
        best = max(best, float(old - new))
    return best


@pytest.mark.parametrize("size", [3, 5, 12, 40, 90])
def test_improve_route_keeps_stops_and_never_lengthens(size):
    """A random order gets shorter, keeps every stop once and ends at 2-opt optimality."""
    rng = np.random.default_rng(size)
    problem = random_problem(rng, size, 1)
    geometry = Geometry(problem)
    sequence = rng.permutation(size)
    improved = tour.improve_route(geometry, size, sequence)
    assert sorted(improved.tolist()) == list(range(size))
    before = tour.route_length(geometry, size, sequence)
    after = tour.route_length(geometry, size, improved)
    assert after <= before + 1e-12
    if size >= 5:
        assert after < before
    path = np.concatenate([[size], improved, [size]])
    assert two_opt_improvement_left(geometry, path) < 1e-9


def test_path_ends_stay_fixed_in_windows_of_a_long_route():
    """Long routes are improved in windows; the depot ends and the stop set are kept."""
    rng = np.random.default_rng(9)
    size = 400
    problem = random_problem(rng, size, 1)
    geometry = Geometry(problem)
    sequence = rng.permutation(size)
    improved = tour.improve_route(geometry, size, sequence, focus=np.array([10, 200, 390]))
    assert sorted(improved.tolist()) == list(range(size))
    assert tour.route_length(geometry, size, improved) < tour.route_length(geometry, size, sequence)
    window = np.concatenate([[size], sequence[:60]])
    fixed = tour.improve_path(geometry, window)
    assert fixed[0] == window[0] and fixed[-1] == window[-1]
    assert path_length(geometry, fixed) <= path_length(geometry, window) + 1e-12


def test_coincident_points_are_handled():
    """All stops on one spot (zero distances) neither crash nor loop forever."""
    problem = random_problem(np.random.default_rng(0), 0, 1)
    depot = problem.depots[0]
    from service.core import Problem

    same = Problem([depot], np.repeat(depot[None], 10, axis=0))
    geometry = Geometry(same)
    improved = tour.improve_route(geometry, 10, np.arange(10))
    assert sorted(improved.tolist()) == list(range(10))
    assert tour.route_length(geometry, 10, improved) == 0.0
