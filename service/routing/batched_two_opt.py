"""Lengths of many small closed tours at once: nearest neighbour, then best-improvement 2-opt,
vectorized over the tours (numpy).

A cheap judge of allocations, not a router: the policy's decoder uses it to choose between
its candidate allocations (``policy.decoding.arbitrated_allocation``) within the fast path's
budget, and LKH then routes the chosen one. One round scores every 2-opt move of every tour
at once (an ``(R, K, K)`` array for R tours of at most K nodes) and applies each tour's best
move, so a batch of tours costs about as many rounds as its longest tour needs. Or-opt is left
out: on the policy's validation instances the 2-opt lengths already picked the candidate that
LKH routes shorter as often as LKH itself (docs/training-notes.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: A safety bound on the rounds, per node of the longest tour (local optima come long before).
MAX_ROUNDS_PER_NODE = 20


def two_opt_lengths(depots: np.ndarray, stops: Sequence[np.ndarray]) -> np.ndarray:
    """(R,) the length of a 2-opt local optimum of the closed tour from ``depots[r]`` through
    the points ``stops[r]`` ((k_r, 2) each; an empty tour has length 0). Deterministic: moves
    are taken best first, ties to the lowest (i, j). For tours drawn from one set of points
    (the candidates of one instance), ``indexed_two_opt_lengths``."""
    depots = np.asarray(depots, dtype=np.float64).reshape(-1, 2)
    count = len(stops)
    if count != len(depots):
        raise ValueError("one depot per tour")
    if count == 0:
        return np.zeros(0)
    sizes = np.array([len(s) for s in stops], dtype=np.int64)
    points = np.concatenate(
        [depots, *(np.asarray(s, dtype=np.float64).reshape(-1, 2) for s in stops)]
    )
    # Row r: its depot (point r), then its stops (points after the depots, in order).
    nodes = np.repeat(np.arange(count)[:, None], int(sizes.max()) + 1, axis=1)
    tour = np.repeat(np.arange(count), sizes)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    stop = np.arange(len(tour))
    nodes[tour, stop - starts[tour] + 1] = count + stop
    return indexed_two_opt_lengths(points, nodes, sizes)


def indexed_two_opt_lengths(
    points: np.ndarray,
    nodes: np.ndarray,
    sizes: np.ndarray,
    path_ends: np.ndarray | None = None,
) -> np.ndarray:
    """``two_opt_lengths`` of tours given as rows of indices into ``points`` ((N, 2)):
    ``nodes[r, 0]`` is tour r's depot, ``nodes[r, 1 : sizes[r] + 1]`` its stops, and the
    padding after them must be the depot again (its edges have length 0). ``path_ends[r]``
    (a position in ``1 .. sizes[r]``, or 0 for none): that stop is where row r's path ends,
    so the edge between it and the depot costs nothing and the length is the path's from
    the depot through the other stops to it."""
    points = np.asarray(points, dtype=np.float64)
    nodes = np.asarray(nodes, dtype=np.int64)
    sizes = np.asarray(sizes, dtype=np.int64)
    count, width = nodes.shape
    if count == 0:
        return np.zeros(0)
    if width < int(sizes.max()) + 1:
        raise ValueError("every tour needs its depot and its stops in its row")
    # Each tour's (K, K) block from its own points, gathered at once: O(R K^2), whatever the
    # number of points, and no per-tour work in Python.
    coords = points[nodes]  # (R, K, 2); padding sits on the depot
    delta = coords[:, :, None, :] - coords[:, None, :, :]
    dist = np.hypot(delta[..., 0], delta[..., 1])  # (R, K, K)
    if path_ends is not None:
        ends = np.asarray(path_ends, dtype=np.int64)
        paths = np.flatnonzero(ends > 0)
        dist[paths, 0, ends[paths]] = 0.0
        dist[paths, ends[paths], 0] = 0.0
    node = np.arange(width)
    # One more position holding the depot closes every tour, so that the edge leaving
    # position p and the nodes one position on are views of one gathered block.
    order = np.concatenate(
        [_nearest_neighbour(dist, sizes), np.zeros((count, 1), dtype=np.int64)], axis=1
    )
    # Move (i, j) reverses positions i+1..j: valid for i + 2 <= j <= k_r (position k_r + 1
    # is the depot again).
    triangle = node[None, :] >= node[:, None] + 2
    valid = triangle[None] & (node[None, None, :] <= sizes[:, None, None])
    # Added to the gains: -inf where a move is not valid (a mask add is cheaper than a
    # boolean assignment).
    barrier = np.where(valid, 0.0, -np.inf)
    tolerance = 1e-12 * (1.0 + float(dist.max()))
    flat = dist.reshape(-1)
    live = np.arange(count)  # tours still improving: a tour without a move is done for good
    for _ in range(MAX_ROUNDS_PER_NODE * width):
        tours = order[live]
        # One flat gather of every live tour's distance block in tour order (L, K+1, K+1).
        rows = (live * (width * width))[:, None] + tours * width
        block = flat[rows[:, :, None] + tours[:, None, :]]
        edge = np.diagonal(block, offset=1, axis1=1, axis2=2)  # (L, K): position p to p + 1
        gain = edge[:, :, None] + edge[:, None, :]
        gain -= block[:, :-1, :-1]  # D[o_i, o_j]
        gain -= block[:, 1:, 1:]  # D[o_i+1, o_j+1]
        gain += barrier[live]
        gains = gain.reshape(len(live), -1)
        best = gains.argmax(axis=1)
        improving = gains[np.arange(len(live)), best] > tolerance
        live, best, tours = live[improving], best[improving], tours[improving]
        if len(live) == 0:
            break
        first, last = np.divmod(best, width)
        inside = (node[None, :] > first[:, None]) & (node[None, :] <= last[:, None])
        source = np.where(inside, first[:, None] + 1 + last[:, None] - node[None, :], node)
        order[live, :width] = np.take_along_axis(tours[:, :width], source, axis=1)
    rows = np.arange(count)
    return np.asarray(dist[rows[:, None], order[:, :-1], order[:, 1:]].sum(axis=1))


def _nearest_neighbour(dist: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """(R, K) each tour's nodes in nearest-neighbour order from the depot (lowest index on
    ties); positions after a tour's last stop hold the depot (0)."""
    count, width, _ = dist.shape
    rows = np.arange(count)
    order = np.zeros((count, width), dtype=np.int64)
    visited = np.arange(width)[None, :] > sizes[:, None]  # padding counts as visited
    visited[:, 0] = True
    current = np.zeros(count, dtype=np.int64)
    for position in range(1, width):
        active = position <= sizes
        if not active.any():
            break
        step = np.where(visited, np.inf, dist[rows, current]).argmin(axis=1)
        step = np.where(active, step, 0)
        order[:, position] = step
        visited[rows[active], step[active]] = True
        current = np.where(active, step, current)
    return order
