"""A pure-numpy tour solver: nearest neighbour, then 2-opt and or-opt until neither improves.

The fallback behind the same protocol as ``LKHSolver`` (for tests, and for a machine where the
native solver is unavailable). Every move evaluation is one vectorised numpy expression over
all candidate moves, and the best move is applied ("best improvement"), so the result is
deterministic. It is a few percent longer than LKH on random tours of 50-200 stops and much
slower on large ones (each move costs O(N^2)); LKH stays the serving solver.

A tour is an array of node indices with the depot (node 0) at position 0; edge ``p`` joins
``tour[p]`` and ``tour[(p + 1) % N]``. No move ever moves position 0, so the depot stays first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InvalidParameterError
from .exact import closed_form_order
from .protocol import OrderEachTour
from .unit_frame import as_tour_arrays, unit_frame

# A move must shorten the tour by more than this fraction of its length: it keeps rounding
# noise (a "gain" of 1e-17) from cycling between equal tours.
_RELATIVE_EPSILON = 1e-12


def distance_matrix(nodes: np.ndarray) -> np.ndarray:
    delta = nodes[:, None, :] - nodes[None, :, :]
    return np.hypot(delta[..., 0], delta[..., 1])


def nearest_neighbour_tour(distances: np.ndarray) -> np.ndarray:
    """Greedy tour from node 0: always go to the closest unvisited node (lowest index on ties)."""
    size = len(distances)
    tour = np.empty(size, dtype=np.int64)
    visited = np.zeros(size, dtype=bool)
    current = 0
    for position in range(size):
        tour[position] = current
        visited[current] = True
        if position + 1 < size:
            row = np.where(visited, np.inf, distances[current])
            current = int(np.argmin(row))
    return tour


def best_two_opt_move(distances: np.ndarray, tour: np.ndarray) -> tuple[float, int, int]:
    """(gain, i, j) of the best 2-opt move: replace edges i and j by (t_i, t_j), (t_i+1, t_j+1).

    Applying it reverses ``tour[i + 1 : j + 1]``; ``gain < 0`` means the tour gets shorter.
    """
    heads = tour
    tails = np.roll(tour, -1)
    edge = distances[heads, tails]
    delta = (
        distances[heads[:, None], heads[None, :]]
        + distances[tails[:, None], tails[None, :]]
        - edge[:, None]
        - edge[None, :]
    )
    delta[np.tril_indices(len(tour))] = np.inf  # only i < j (each move once)
    flat = int(np.argmin(delta))
    i, j = divmod(flat, len(tour))
    return float(delta[i, j]), i, j


def best_or_opt_move(
    distances: np.ndarray, tour: np.ndarray, max_segment: int
) -> tuple[float, int, int, int, bool]:
    """(gain, start, length, edge, reversed) of the best move of a segment of 1..max_segment stops.

    The segment ``tour[start : start + length]`` (never the depot) is cut out and reinserted,
    possibly reversed, between the ends of edge ``edge`` of the current tour.
    """
    size = len(tour)
    heads = tour
    tails = np.roll(tour, -1)
    edge = distances[heads, tails]
    best = (np.inf, 0, 0, 0, False)
    for length in range(1, min(max_segment, size - 2) + 1):
        starts = np.arange(1, size - length + 1)  # segment positions start..start+length-1
        first = tour[starts]
        last = tour[starts + length - 1]
        before = tour[starts - 1]
        after = tour[(starts + length) % size]
        removal = distances[before, first] + distances[last, after] - distances[before, after]
        forward = (
            distances[heads[None, :], first[:, None]]
            + distances[last[:, None], tails[None, :]]
            - edge[None, :]
        )
        backward = (
            distances[heads[None, :], last[:, None]]
            + distances[first[:, None], tails[None, :]]
            - edge[None, :]
        )
        # Edges start-1 .. start+length-1 touch the segment: inserting there is no move.
        positions = np.arange(size)[None, :]
        touching = (positions >= starts[:, None] - 1) & (positions <= starts[:, None] + length - 1)
        for is_reversed, insertion in ((False, forward), (True, backward)):
            if is_reversed and length == 1:
                continue  # a single stop reversed is the same move
            delta = np.where(touching, np.inf, insertion - removal[:, None])
            flat = int(np.argmin(delta))
            row, column = divmod(flat, size)
            if delta[row, column] < best[0]:
                best = (float(delta[row, column]), int(starts[row]), length, column, is_reversed)
    return best


def apply_or_opt(
    tour: np.ndarray, start: int, length: int, edge: int, is_reversed: bool
) -> np.ndarray:
    segment = tour[start : start + length]
    if is_reversed:
        segment = segment[::-1]
    head = tour[edge]  # the segment goes right after this node
    rest = np.concatenate([tour[:start], tour[start + length :]])
    cut = int(np.flatnonzero(rest == head)[0]) + 1
    return np.concatenate([rest[:cut], segment, rest[cut:]])


def tour_cost(distances: np.ndarray, tour: np.ndarray) -> float:
    return float(distances[tour, np.roll(tour, -1)].sum())


def improve(distances: np.ndarray, tour: np.ndarray, max_segment: int, max_moves: int):
    """2-opt to a local optimum, then one or-opt move, repeated until neither improves."""
    tour = tour.copy()
    for _ in range(max_moves):
        tolerance = _RELATIVE_EPSILON * max(tour_cost(distances, tour), 1e-300)
        gain, i, j = best_two_opt_move(distances, tour)
        if gain < -tolerance:
            tour[i + 1 : j + 1] = tour[i + 1 : j + 1][::-1].copy()
            continue
        gain, start, length, edge, is_reversed = best_or_opt_move(distances, tour, max_segment)
        if gain < -tolerance:
            tour = apply_or_opt(tour, start, length, edge, is_reversed)
            continue
        break
    return tour


@dataclass(frozen=True)
class TwoOptSolver(OrderEachTour):
    """Nearest neighbour + best-improvement 2-opt + or-opt (segments of 1..``max_segment``)."""

    max_segment: int = 3
    max_moves_per_stop: int = 50  # a safety bound; local optima come long before it
    name: str = "two-opt"

    def __post_init__(self) -> None:
        if self.max_segment < 1 or self.max_moves_per_stop < 1:
            raise InvalidParameterError("max_segment and max_moves_per_stop must be positive")

    def order(self, depot: np.ndarray, stops: np.ndarray) -> np.ndarray:
        depot, stops = as_tour_arrays(depot, stops)
        tiny = closed_form_order(depot, stops)
        if tiny is not None:
            return tiny
        unit = unit_frame(depot, stops)
        if unit is None:  # all stops on the depot: every order is optimal (length 0)
            return np.arange(len(stops))
        distances = distance_matrix(unit)
        tour = nearest_neighbour_tour(distances)
        tour = improve(distances, tour, self.max_segment, self.max_moves_per_stop * len(unit))
        return tour[1:] - 1
