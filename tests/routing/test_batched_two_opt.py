"""The batched 2-opt judge: nearest neighbour + best-improvement 2-opt, tour by tour, batched."""

import numpy as np
import pytest

from service.routing.batched_two_opt import two_opt_lengths


def _reference_length(depot: np.ndarray, stops: np.ndarray) -> float:
    """Plain-Python nearest neighbour from the depot, then best-improvement 2-opt (lowest
    (i, j) on ties) on the closed tour: what the batched version must compute."""
    points = [tuple(depot)] + [tuple(p) for p in stops]

    def d(a, b):
        return float(np.hypot(a[0] - b[0], a[1] - b[1]))

    order, left = [0], set(range(1, len(points)))
    while left:
        here = points[order[-1]]
        order.append(min(sorted(left), key=lambda j: d(here, points[j])))
        left.remove(order[-1])
    size = len(order)
    while size >= 4:
        best, move = 1e-12 * 2, None
        for i in range(size):
            for j in range(i + 2, size):
                a, b = points[order[i]], points[order[i + 1]]
                c, e = points[order[j]], points[order[(j + 1) % size]]
                gain = d(a, b) + d(c, e) - d(a, c) - d(b, e)
                if gain > best:
                    best, move = gain, (i, j)
        if move is None:
            break
        i, j = move
        order[i + 1 : j + 1] = order[i + 1 : j + 1][::-1]
    return sum(d(points[order[k]], points[order[(k + 1) % size]]) for k in range(size))


def test_lengths_match_a_plain_python_two_opt_tour_by_tour():
    """Tours of 0 to 30 stops batched together get the lengths the reference computes alone."""
    rng = np.random.default_rng(4)
    depots = rng.random((12, 2))
    stops = [rng.random((int(k), 2)) for k in rng.integers(0, 31, 12)]
    stops[0] = stops[0][:0]  # an empty tour
    got = two_opt_lengths(depots, stops)
    expected = [_reference_length(d, s) for d, s in zip(depots, stops)]
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    assert got[0] == 0.0


def test_hand_tours_have_their_optimal_lengths():
    """One stop: there and back; the four corners of a unit square from one of them: the
    perimeter 4, whatever order the stops come in; batching does not change a tour's length."""
    square = np.array([[1.0, 1.0], [0.0, 1.0], [1.0, 0.0]])
    got = two_opt_lengths(
        np.array([[0.0, 0.0], [0.0, 0.0], [3.0, 4.0]]),
        [square, square[::-1], np.array([[0.0, 0.0]])],
    )
    np.testing.assert_allclose(got, [4.0, 4.0, 10.0])
    alone = two_opt_lengths(np.array([[3.0, 4.0]]), [np.array([[0.0, 0.0]])])
    assert alone[0] == pytest.approx(10.0)


def test_two_opt_improves_the_nearest_neighbour_tour_to_the_best_order():
    """A layout whose nearest-neighbour tour (2.876) is 11 % longer than the best order: the
    result is the best of all 720 orders (brute force)."""
    from itertools import permutations

    from service.routing.batched_two_opt import _nearest_neighbour

    depot = np.array([0.5, 0.5])
    stops = np.array([[0.9, 0.0], [0.7, 0.2], [0.9, 0.5], [0.3, 0.4], [0.0, 0.1], [0.7, 0.6]])
    nodes = np.vstack([depot, stops])
    dist = np.hypot(*(nodes[:, None] - nodes[None]).transpose(2, 0, 1))
    first = _nearest_neighbour(dist[None], np.array([6]))[0]
    nearest = sum(dist[first[k], first[(k + 1) % 7]] for k in range(7))
    best = min(
        sum(dist[t[k], t[k + 1]] for k in range(7))
        for order in permutations(range(1, 7))
        for t in [[0, *order, 0]]
    )
    assert nearest == pytest.approx(2.8763, abs=1e-4) and best == pytest.approx(2.5850, abs=1e-4)
    (got,) = two_opt_lengths(depot[None], [stops])
    assert got == pytest.approx(best, abs=1e-12)


def test_a_path_end_makes_the_way_home_free():
    """With ``path_ends`` the length is a path from the depot through the stops to that stop:
    never below the best such path (brute force), never above the closed tour through it,
    and exact on a line; rows without a path end are closed tours as before."""
    from itertools import permutations

    from service.routing.batched_two_opt import indexed_two_opt_lengths

    rng = np.random.default_rng(8)
    for _ in range(20):
        points = rng.random((6, 2))  # 0: depot, 1-4: stops, 5: the path's end
        nodes = np.array([[0, 1, 2, 3, 4, 5], [0, 1, 2, 3, 4, 5]])
        sizes = np.array([5, 5])
        path, closed = indexed_two_opt_lengths(points, nodes, sizes, np.array([5, 0]))
        d = np.hypot(*(points[:, None] - points[None]).transpose(2, 0, 1))
        best = min(
            d[0, o[0]] + sum(d[o[k], o[k + 1]] for k in range(3)) + d[o[3], 5]
            for o in permutations(range(1, 5))
        )
        assert best - 1e-12 <= path <= closed - d[0, 5] + d[0, 5] + 1e-12
        assert closed == pytest.approx(indexed_two_opt_lengths(points, nodes[:1], sizes[:1])[0])
    line = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    got = indexed_two_opt_lengths(line, np.array([[0, 1, 2, 3]]), np.array([3]), np.array([3]))
    assert got[0] == pytest.approx(3.0)
