"""Exact references for the tour solvers' tests."""

import numpy as np


def held_karp_length(depot: np.ndarray, stops: np.ndarray) -> float:
    """Length of the optimal closed tour depot -> all stops -> depot (Held-Karp, O(2^k k^2)).

    ``best[mask, j]``: shortest path from the depot through the stops in ``mask``, ending at
    stop ``j`` (which is in ``mask``). Vectorised over ``j`` and the predecessor.
    """
    k = len(stops)
    if k == 0:
        return 0.0
    nodes = np.concatenate([np.asarray(depot, dtype=np.float64)[None], stops])
    d = np.hypot(*(nodes[:, None, :] - nodes[None, :, :]).transpose(2, 0, 1))
    from_depot, between = d[0, 1:], d[1:, 1:]
    best = np.full((1 << k, k), np.inf)
    for j in range(k):
        best[1 << j, j] = from_depot[j]
    bits = (np.arange(1 << k)[:, None] >> np.arange(k)[None, :]) & 1
    for mask in range(1, 1 << k):
        members = bits[mask].astype(bool)
        if members.sum() < 2:
            continue
        for j in np.flatnonzero(members):
            previous = mask & ~(1 << j)
            best[mask, j] = np.min(best[previous] + between[:, j])
    return float(np.min(best[(1 << k) - 1] + from_depot))
