"""Properties every tour solver must have: LKH and the numpy fallback alike."""

import threading

import numpy as np
import pytest

from service.core.solution import tour_length
from service.routing import LKHSolver
from service.routing.numpy_tsp import TwoOptSolver

from .exact import held_karp_length

SOLVERS = [LKHSolver(), TwoOptSolver()]
ids = [solver.name for solver in SOLVERS]


def _length(depot, stops, order):
    return tour_length(np.asarray(depot, dtype=float), np.asarray(stops, dtype=float)[order])


def _is_permutation(order, k):
    return sorted(np.asarray(order).tolist()) == list(range(k))


@pytest.mark.parametrize("solver", SOLVERS, ids=ids)
@pytest.mark.parametrize("k", [0, 1, 2, 3])
def test_tiny_tours_are_closed_form(solver, k):
    """0-3 stops: a permutation of the stops with the optimal length."""
    rng = np.random.default_rng(k)
    depot, stops = rng.random(2), rng.random((k, 2))
    order = solver.order(depot, stops)
    assert _is_permutation(order, k)
    assert _length(depot, stops, order) == pytest.approx(held_karp_length(depot, stops), abs=1e-15)


@pytest.mark.parametrize("solver", SOLVERS, ids=ids)
def test_order_is_a_permutation_of_the_stops_after_the_depot(solver):
    """The tour starts at the depot: ``order`` indexes the stops only, each exactly once."""
    rng = np.random.default_rng(1)
    depot, stops = rng.random(2), rng.random((60, 2))
    order = solver.order(depot, stops)
    assert _is_permutation(order, 60)
    # The first stop is adjacent to the depot in the closed tour.
    assert _length(depot, stops, order) == pytest.approx(
        np.hypot(*(stops[order[0]] - depot))
        + np.hypot(*np.diff(stops[order], axis=0).T).sum()
        + np.hypot(*(stops[order[-1]] - depot))
    )


@pytest.mark.parametrize("solver", SOLVERS, ids=ids)
def test_scale_and_shift_do_not_change_the_tour(solver):
    """A map in the unit square, in metres and in kilometres (shifted) gets the same order."""
    rng = np.random.default_rng(2)
    depot, stops = rng.random(2), rng.random((40, 2))
    unit = solver.order(depot, stops)
    metres = solver.order(depot * 2500.0 + 1e5, stops * 2500.0 + 1e5)
    kilometres = solver.order(depot * 2.5 - 7.0, stops * 2.5 - 7.0)
    np.testing.assert_array_equal(metres, unit)
    np.testing.assert_array_equal(kilometres, unit)


@pytest.mark.parametrize("solver", SOLVERS, ids=ids)
def test_collinear_stops(solver):
    """Stops on a line through the depot: out to one end, back through the others: 2 * span."""
    xs = np.random.default_rng(3).permutation(np.arange(-4.0, 10.0))
    xs = xs[xs != 0.0]
    stops = np.stack([xs, 0.5 * xs], axis=1)  # on the line y = x / 2 through the depot
    order = solver.order(np.zeros(2), stops)
    assert _is_permutation(order, len(xs))
    span = np.hypot(9.0 - (-4.0), 0.5 * (9.0 - (-4.0)))
    assert _length(np.zeros(2), stops, order) == pytest.approx(2 * span, rel=1e-12)


@pytest.mark.parametrize("solver", SOLVERS, ids=ids)
def test_duplicate_stops(solver):
    """Every stop three times: the tour has the length of the distinct stops' optimum."""
    rng = np.random.default_rng(4)
    depot, distinct = rng.random(2), rng.random((8, 2))
    stops = np.repeat(distinct, 3, axis=0)[rng.permutation(24)]
    order = solver.order(depot, stops)
    assert _is_permutation(order, 24)
    optimum = held_karp_length(depot, distinct)
    tolerance = 1e-9 if isinstance(solver, LKHSolver) else 0.05
    assert _length(depot, stops, order) == pytest.approx(optimum, rel=tolerance)


@pytest.mark.parametrize("solver", SOLVERS, ids=ids)
def test_coincident_stops_away_from_the_depot(solver):
    """All stops at one point: there and back."""
    stops = np.full((12, 2), 3.0)
    order = solver.order(np.array([0.0, -1.0]), stops)
    assert _is_permutation(order, 12)
    assert _length(np.array([0.0, -1.0]), stops, order) == pytest.approx(10.0)


@pytest.mark.parametrize("solver", SOLVERS, ids=ids)
def test_stops_on_the_depot(solver):
    """Stops on the depot cost nothing: alone (length 0) and among other stops."""
    depot = np.array([0.5, 0.5])
    assert _length(depot, np.tile(depot, (9, 1)), solver.order(depot, np.tile(depot, (9, 1)))) == 0
    rng = np.random.default_rng(5)
    others = rng.random((7, 2))
    mixed = np.concatenate([others, np.tile(depot, (4, 1))])[rng.permutation(11)]
    order = solver.order(depot, mixed)
    assert _is_permutation(order, 11)
    tolerance = 1e-9 if isinstance(solver, LKHSolver) else 0.05
    assert _length(depot, mixed, order) == pytest.approx(
        held_karp_length(depot, others), rel=tolerance
    )


@pytest.mark.parametrize("solver", SOLVERS, ids=ids)
def test_deterministic_across_calls_and_instances(solver):
    """Same input, same tour: also after solving other tours (no state leaks between calls)."""
    rng = np.random.default_rng(6)
    a, b = (rng.random(2), rng.random((80, 2))), (rng.random(2), rng.random((45, 2)))
    first = solver.order(*a)
    solver.order(*b)
    np.testing.assert_array_equal(solver.order(*a), first)
    np.testing.assert_array_equal(type(solver)().order(*a), first)


@pytest.mark.parametrize("solver", SOLVERS, ids=ids)
def test_order_many_tours_are_optimal_against_held_karp(solver):
    """Each tour order_many returns (sizes 0-11, some with coincident stops) is a permutation
    whose length equals the Held-Karp optimum (LKH: 1e-9 relative; 2-opt: within 5 %)."""
    rng = np.random.default_rng(7)
    tours = [(rng.random(2), rng.random((k, 2))) for k in (0, 1, 5, 8, 10, 11)]
    shared = rng.random((4, 2))
    tours.append((rng.random(2), shared[rng.integers(0, 4, 30)]))  # 30 tasks on 4 points
    orders = solver.order_many(tours)
    assert len(orders) == len(tours)
    tolerance = 1e-9 if isinstance(solver, LKHSolver) else 0.05
    for order, (depot, stops) in zip(orders, tours, strict=True):
        assert _is_permutation(order, len(stops))
        optimum = held_karp_length(depot, np.unique(stops, axis=0))
        assert _length(depot, stops, order) == pytest.approx(optimum, rel=tolerance, abs=1e-15)


@pytest.mark.parametrize("solver", SOLVERS, ids=ids)
def test_concurrent_calls_give_the_serial_answers(solver):
    """Threads calling one solver at once get exactly what serial calls get."""
    rng = np.random.default_rng(8)
    tours = [(rng.random(2), rng.random((25, 2))) for _ in range(8)]
    expected = [solver.order(d, s) for d, s in tours]
    results = [None] * len(tours)

    def work(index):
        results[index] = solver.order(*tours[index])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(tours))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for got, want in zip(results, expected, strict=True):
        np.testing.assert_array_equal(got, want)
