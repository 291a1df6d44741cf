"""LKHSolver: exact on small tours, the known eil51 optimum, configurable and validated."""

import numpy as np
import pytest

from service.core import InvalidParameterError, load_mtsplib
from service.core.solution import tour_length
from service.core.tsplib import _data_file, parse_tsplib
from service.routing.lkh import LKHSolver, solve_tsplib

from .exact import held_karp_length


@pytest.mark.parametrize("solver", [LKHSolver(), LKHSolver.lkh_defaults()], ids=["tuned", "lkh"])
def test_equals_held_karp_on_small_tours(solver):
    """Random tours of up to 10 nodes (depot + 9 stops): LKH's length equals the exact optimum."""
    rng = np.random.default_rng(2024)
    for k in [7, 8, 9] * 10:
        depot, stops = rng.random(2), rng.random((k, 2))
        length = tour_length(depot, stops[solver.order(depot, stops)])
        assert length == pytest.approx(held_karp_length(depot, stops), rel=1e-9)


def _rounded_length(points, tour):
    closed = points[list(tour) + [tour[0]]]
    return float(np.floor(np.hypot(*np.diff(closed, axis=0).T) + 0.5).sum())


def test_eil51_rounded_optimum_is_426():
    """eil51 as TSPLIB defines it (distances rounded to integers): LKH finds the optimum 426."""
    text = _data_file("eil51.tsp").read_text()
    _, points = parse_tsplib(text)
    tour = solve_tsplib(text)
    assert sorted(tour) == list(range(51)) and tour[0] == 0
    assert _rounded_length(points, tour) == 426.0


def test_eil51_unrounded_optimum():
    """eil51 with unrounded distances (the service's metric): the optimum 428.8718 (LKH)."""
    problem = load_mtsplib("eil51", num_robots=1)
    order = LKHSolver().order(problem.depots[0], problem.tasks)
    length = tour_length(problem.depots[0], problem.tasks[order])
    assert length == pytest.approx(428.871756, abs=1e-5)
    # Shorter in true distance than the tour that is optimal for the rounded metric.
    text = _data_file("eil51.tsp").read_text()
    _, points = parse_tsplib(text)
    rounded_optimal = solve_tsplib(text)
    closed = points[rounded_optimal + [0]]
    assert length < np.hypot(*np.diff(closed, axis=0).T).sum()


def test_tuned_defaults_match_lkh_defaults_on_100_stop_tours():
    """The tuned parameters lose at most 0.1 % of mean tour length against LKH's own defaults."""
    rng = np.random.default_rng(99)
    tours = [(rng.random(2), rng.random((100, 2))) for _ in range(3)]

    def mean_length(solver):
        return np.mean([tour_length(d, s[solver.order(d, s)]) for d, s in tours])

    assert mean_length(LKHSolver()) <= 1.001 * mean_length(LKHSolver.lkh_defaults())


def test_parameter_file_lists_what_is_set():
    """The parameter string carries the tuned settings; lkh_defaults() only RUNS and SEED."""
    assert LKHSolver().parameters.splitlines() == [
        "RUNS = 1",
        "SEED = 12345",
        "MAX_TRIALS = 5",
        "INITIAL_PERIOD = 10",
        "ASCENT_CANDIDATES = 20",
        "INITIAL_TOUR_ALGORITHM = GREEDY",
        "PROBLEM_FILE = :stdin:",
    ]
    shipped = LKHSolver.lkh_defaults(seed=7).parameters
    assert shipped == "RUNS = 1\nSEED = 7\nPROBLEM_FILE = :stdin:\n"
    custom = LKHSolver(
        runs=2, subgradient=False, max_candidates=4, candidate_set_type="DELAUNAY"
    ).parameters
    for line in ("RUNS = 2", "SUBGRADIENT = NO", "MAX_CANDIDATES = 4"):
        assert line in custom.splitlines()
    assert "CANDIDATE_SET_TYPE = DELAUNAY" in custom.splitlines()


@pytest.mark.parametrize(
    "overrides",
    [
        {"runs": 0},
        {"max_trials": 0},
        {"initial_period": -1},
        {"max_candidates": 2.5},
        {"ascent_candidates": True},
        {"candidate_set_type": "SPIRAL"},
        {"initial_tour_algorithm": "RANDOM-WALK"},
        {"seed": -1},
    ],
)
def test_invalid_parameters_are_rejected(overrides):
    """Every parameter is checked at construction, so a typo never reaches LKH."""
    with pytest.raises(InvalidParameterError):
        LKHSolver(**overrides)


def test_different_seeds_are_still_valid_tours():
    """The seed is passed to LKH: another seed gives a (possibly different) valid optimum."""
    rng = np.random.default_rng(3)
    depot, stops = rng.random(2), rng.random((9, 2))
    optimum = held_karp_length(depot, stops)
    for seed in (1, 2, 3):
        order = LKHSolver(seed=seed).order(depot, stops)
        assert tour_length(depot, stops[order]) == pytest.approx(optimum, rel=1e-9)


def test_native_order_solves_tiny_tours_with_lkh_too():
    """native_order (LKH without the closed form) finds the same optimum on 3-6 stops."""
    rng = np.random.default_rng(12)
    for k in (3, 4, 5, 6):
        depot, stops = rng.random(2), rng.random((k, 2))
        order = LKHSolver().native_order(depot, stops)
        assert sorted(order.tolist()) == list(range(k))
        assert tour_length(depot, stops[order]) == pytest.approx(
            held_karp_length(depot, stops), rel=1e-9
        )
