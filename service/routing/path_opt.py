"""2-opt and or-opt (segments of 1-3 stops, both ways) on a path with fixed ends, in numpy.

The one implementation of both moves, shared by ``TwoOptSolver`` (a closed tour is the path
``depot .. depot``) and the search's intra-route polishing (``service.search.tour``, which also
improves windows of long routes: a sub-path whose ends stay put).

Each round scores every 2-opt and or-opt move of the path at once from its distance block
(``O(L^2)`` numbers) and applies the best one ("best improvement", so the result is
deterministic); starting from a good tour with a few changed spots, a handful of rounds reach
the 2-opt/or-opt local optimum.
"""

from __future__ import annotations

import time
from functools import lru_cache

import numpy as np

#: Up to this many nodes, every move of a path is listed once in a cached table and scored
#: with six gathers (small paths: numpy's per-call overhead, not arithmetic, is the cost).
TABLE_NODES = 72
_SEGMENT_LENGTHS = (1, 2, 3)

#: A move is the tuple ``(delta, kind, a, b, reverse)`` (see ``_best_move``).
Move = tuple[float, int, int, int, bool]


@lru_cache(maxsize=TABLE_NODES + 1)
def _move_table(count: int):
    """All 2-opt and or-opt moves of a path of ``count`` nodes, as index arrays.

    The change of a move is ``sum(block[t]) - sum(edges[u])`` over three flat block indices
    ``t`` and three edge indices ``u`` (edge ``last`` is a zero sentinel; block entry 0 is
    the zero distance of node 0 to itself, padding the 2-opt moves' third term).
    Returns ``(t1, t2, t3, u1, u2, u3, kind, a, b, reverse)``.
    """
    last = count - 1
    columns: list[list[np.ndarray]] = [[] for _ in range(10)]

    def add(t1, t2, t3, u1, u2, u3, kind, a, b, reverse):
        for column, values in zip(columns, (t1, t2, t3, u1, u2, u3, kind, a, b, reverse)):
            column.append(np.broadcast_to(values, np.shape(a)).ravel())

    i, j = np.nonzero(_two_opt_mask(last)) if last >= 3 else (np.zeros(0, int),) * 2
    add(i * count + j, (i + 1) * count + j + 1, 0, i, j, last, 0, i, j, False)
    for span in _SEGMENT_LENGTHS:
        if last - span < 1 or last < span + 2:
            continue
        rows, cols = np.nonzero(_or_opt_mask(last, span))
        a = rows + 1
        e = a + span - 1
        for reverse in (False, True) if span > 1 else (False,):
            near, far = (e, a) if reverse else (a, e)
            add(
                (a - 1) * count + e + 1,
                cols * count + near,
                far * count + cols + 1,
                a - 1,
                e,
                cols,
                span,
                a,
                cols,
                reverse,
            )
    return tuple(np.concatenate(c) for c in columns)


def _best_move_table(block: np.ndarray, tolerance: float, symmetric: bool = True):
    count = block.shape[0]
    t1, t2, t3, u1, u2, u3, kind, a, b, reverse = _move_table(count)
    if len(t1) == 0:
        return None
    flat = block.ravel()
    edges = np.zeros(count)
    edges[:-1] = block[np.arange(count - 1), np.arange(1, count)]
    delta = flat[t1] + flat[t2] + flat[t3] - edges[u1] - edges[u2] - edges[u3]
    if not symmetric:  # reversing a stretch changes its own cost: only forward or-opt
        delta = np.where((kind == 0) | reverse, np.inf, delta)
    best = int(np.argmin(delta))
    if delta[best] < -tolerance:
        return (delta[best], int(kind[best]), int(a[best]), int(b[best]), bool(reverse[best]))
    return None


@lru_cache(maxsize=512)
def _two_opt_mask(last: int) -> np.ndarray:
    """Valid 2-opt pairs (i, j) of a path p_0..p_last: 0 <= i, i + 2 <= j <= last - 1."""
    i = np.arange(last)[:, None]
    j = np.arange(last)[None, :]
    return (j >= i + 2) & (j <= last - 1)


@lru_cache(maxsize=1536)
def _or_opt_mask(last: int, span: int) -> np.ndarray:
    """Valid (segment start a, insertion edge j): 1 <= a, a + span - 1 <= last - 1, and the
    edge j (between p_j and p_j+1) does not touch the segment."""
    a = np.arange(1, last - span + 1)[:, None]
    j = np.arange(last)[None, :]
    return (j < a - 1) | (j > a + span - 1)


def _best_move(block: np.ndarray, tolerance: float, symmetric: bool = True):
    """The best improving move on the path whose distance block is ``block``, or None.

    Returns ``(delta, kind, a, b, reverse)``: kind 0 is a 2-opt reversing p_{a+1}..p_b;
    kind ``s >= 1`` moves the segment p_a..p_{a+s-1} to edge ``b``, reversed if ``reverse``.
    """
    last = block.shape[0] - 1
    edges = block[np.arange(last), np.arange(1, last + 1)]  # edges[i] = d(p_i, p_i+1)
    best = None
    if last >= 3 and symmetric:
        reconnect = block[:last, :last] + block[1:, 1:]
        delta = reconnect - edges[:, None] - edges[None, :]
        delta = np.where(_two_opt_mask(last), delta, np.inf)
        flat = int(np.argmin(delta))
        value = delta.flat[flat]
        if value < -tolerance:
            best = (value, 0, flat // last, flat % last, False)
    for span in _SEGMENT_LENGTHS:
        if last - span < 1 or last < span + 2:
            continue
        starts = np.arange(1, last - span + 1)
        ends = starts + span - 1
        removal = block[starts - 1, ends + 1] - edges[starts - 1] - edges[ends]
        # insert between p_j and p_j+1: forward p_j, p_a .. p_e, p_j+1 (or reversed)
        # p_j -> p_a and p_e -> p_j+1, in the direction of travel (asymmetric costs)
        forward = block[:last, starts].T + block[ends][:, 1:] - edges[None, :]
        options = [(forward, False)]
        if span > 1 and symmetric:
            # reversed: p_j -> p_e and p_a -> p_j+1 (p_j may be a start, p_j+1 an end)
            options.append((block[:last, ends].T + block[starts][:, 1:] - edges[None, :], True))
        mask = _or_opt_mask(last, span)
        for insertion, reverse in options:
            delta = np.where(mask, insertion + removal[:, None], np.inf)
            flat = int(np.argmin(delta))
            value = delta.flat[flat]
            if value < -tolerance and (best is None or value < best[0]):
                best = (value, span, int(starts[flat // last]), flat % last, reverse)
    return best


def _apply(path: np.ndarray, move) -> np.ndarray:
    _, kind, a, b, reverse = move
    if kind == 0:
        return np.concatenate([path[: a + 1], path[a + 1 : b + 1][::-1], path[b + 1 :]])
    segment = path[a : a + kind]
    if reverse:
        segment = segment[::-1]
    rest = np.concatenate([path[:a], path[a + kind :]])
    cut = b + 1 if b < a else b + 1 - kind  # edge b's left node, counted in ``rest``
    return np.concatenate([rest[:cut], segment, rest[cut:]])


def improve_path(
    path: np.ndarray,
    block: np.ndarray,
    deadline: float | None = None,
    max_rounds: int = 10_000,
    symmetric: bool = True,
) -> np.ndarray:
    """2-opt / or-opt local optimum of ``path`` (its two end nodes stay fixed).

    ``block[i, j]`` is the cost from ``path[i]`` to ``path[j]``. With ``symmetric`` False
    (some cost differs from its reverse) only moves that keep every stretch in its direction
    are made: forward or-opt, whose gains are exact on any matrix.
    """
    if len(path) < 4:
        return path
    tolerance = 1e-12 * (1.0 + float(block.max()))
    finder = _best_move_table if len(path) <= TABLE_NODES else _best_move
    for _ in range(max_rounds):
        move = finder(block, tolerance, symmetric)
        if move is None:
            break
        new_path = _apply(path, move)
        order = _apply(np.arange(len(path)), move)
        block = block[np.ix_(order, order)]
        path = new_path
        if deadline is not None and time.perf_counter() > deadline:
            break
    return path
