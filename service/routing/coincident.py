"""Coincident stops: tasks that share a location are one stop for the tour solver.

LKH slows down sharply on many zero-length edges (1,500 tasks on 3 distinct points took 3.2 s,
2,500 took 17 s). A tour visits coincident stops consecutively without loss (a detour to a
point already visited never shortens the tour), so every tour solver orders the distinct
locations only and the tasks of one location are expanded in place, in index order.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CoincidentStops:
    """``representatives[g]``: index of the first stop of group ``g`` (groups numbered by first
    occurrence); ``group[i]``: the group of stop ``i``."""

    representatives: np.ndarray
    group: np.ndarray

    @property
    def num_distinct(self) -> int:
        return len(self.representatives)

    def expand(self, distinct_order: np.ndarray) -> np.ndarray:
        """The order of all stops from an order of the distinct ones: each group's stops
        consecutively, in index order, where the group's representative is visited."""
        rank = np.empty(self.num_distinct, dtype=np.int64)
        rank[np.asarray(distinct_order, dtype=np.int64)] = np.arange(self.num_distinct)
        return np.argsort(rank[self.group], kind="stable")


def group_coincident(keys: np.ndarray) -> CoincidentStops | None:
    """Groups of equal rows of ``keys`` (``(k, 2)``); None when all rows are distinct."""
    if len(keys) < 2:
        return None
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    if len(first) == len(keys):
        return None
    by_occurrence = np.argsort(first, kind="stable")
    relabel = np.empty(len(first), dtype=np.int64)
    relabel[by_occurrence] = np.arange(len(first))
    return CoincidentStops(
        representatives=first[by_occurrence].astype(np.int64),
        group=relabel[np.asarray(inverse).reshape(-1)],
    )


def distinct_stop_count(stops: np.ndarray) -> int:
    """How many distinct locations a tour solver sees for these stops."""
    groups = group_coincident(np.asarray(stops, dtype=np.float64).reshape(-1, 2))
    return len(stops) if groups is None else groups.num_distinct


def order_distinct(
    order: Callable[[np.ndarray, np.ndarray], np.ndarray], depot: np.ndarray, stops: np.ndarray
) -> np.ndarray:
    """``order(depot, stops)`` computed on the distinct locations of ``stops`` only."""
    stops = np.asarray(stops, dtype=np.float64).reshape(-1, 2)
    groups = group_coincident(stops)
    if groups is None:
        return np.asarray(order(depot, stops), dtype=np.int64)
    return groups.expand(order(depot, stops[groups.representatives]))
