"""Exact ordering of tiny tours by enumeration: cheaper than one LKH call, and optimal."""

from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np

#: Tours of up to this many stops are solved exactly by enumeration (6 stops: 360 tours, about
#: 30 us, several times cheaper than one LKH call, and exact).
EXACT_MAX_STOPS = 6


@lru_cache(maxsize=EXACT_MAX_STOPS + 1)
def _closed_tours(num_stops: int) -> np.ndarray:
    """Every distinct closed tour depot -> stops -> depot as node rows ``[0, ..., 0]``.

    A tour and its reverse have the same length, so only permutations whose first stop has a
    lower index than the last are kept (half of them).
    """
    rows = [
        (0, *(stop + 1 for stop in perm), 0)
        for perm in itertools.permutations(range(num_stops))
        if perm[0] <= perm[-1]
    ]
    tours = np.array(rows, dtype=np.int64)
    tours.setflags(write=False)
    return tours


def closed_form_order(depot: np.ndarray, stops: np.ndarray) -> np.ndarray | None:
    """The optimal order of tiny tours (at most ``EXACT_MAX_STOPS``), or None when larger.

    With 0, 1 or 2 stops every order has the same length; up to ``EXACT_MAX_STOPS`` stops all
    distinct tours are compared exactly (ties go to the lexicographically first order).
    """
    k = len(stops)
    if k <= 2:
        return np.arange(k)
    if k > EXACT_MAX_STOPS:
        return None
    nodes = np.concatenate([np.asarray(depot, dtype=np.float64)[None], stops])
    delta = nodes[:, None, :] - nodes[None, :, :]
    distances = np.hypot(delta[..., 0], delta[..., 1])
    tours = _closed_tours(k)
    lengths = distances[tours[:, :-1], tours[:, 1:]].sum(axis=1)
    return tours[int(np.argmin(lengths)), 1:-1] - 1
