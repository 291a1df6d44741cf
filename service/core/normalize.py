"""Graph normalization (paper section 4.2, eq. 12-19).

Every node (tasks first, then one node per robot at its depot, the paper's order) is mapped to
a canonical frame that does not depend on where the map lies, how large it is or how it is
turned:

* reference edge (eq. 13): the longest edge of the complete graph, i.e. the diameter of the
  point set. It is found on the convex hull (the diameter's ends are hull vertices), so the
  cost is O(N log N + H^2) instead of the O(N^2) of the full cost matrix (eq. 12).
* reference node (eq. 14, garbled in print). Our reading: of the two ends of the reference
  edge, the origin ``i*`` is the one with the higher *aggregation density*, i.e. the smaller
  mean distance to all nodes; the other end is ``j*``.
* eq. 15-17 with the scale fixed. As printed, eq. 17 divides ``(p - p_i*) T`` by ``|v|`` once,
  but ``T`` already carries a factor ``|v|``, so the result still scales with the map. We
  divide by ``|v|^2``: ``p~ = (p - p_i*) T / |v|^2``, which sends ``p_i*`` to (0, 0) and
  ``p_j*`` to (1, 0) and is invariant to shift, positive scale and rotation (property tests).
* reflection, beyond the paper: a mirrored map would give the mirrored frame (y -> -y). We
  pick the mirror image whose nodes' mean y is > 0.
* ties (symmetric layouts: a grid has two equally long diagonals, a regular polygon many
  diameters, a layout symmetric about its diameter has mean y = 0) are decided with a
  tolerance (``TIE_TOLERANCE``, relative to the diameter), never by float rounding: every
  candidate frame (near-longest edge x either end as origin where the densities tie x either
  mirror image where the mean y ties) is built, and the one whose canonical coordinates, node
  by node (x then y), are lexicographically smallest within the tolerance wins. Every step
  compares quantities that shift, scale, rotation and mirroring leave unchanged, so
  transformed copies of a symmetric layout get the same frame (tests with the shipped model).
* robot tokens (eq. 18): 0 for tasks, ``(j + 1) / m`` for robot ``j`` (0-based), so robots
  that share a depot are still distinguishable.

Degenerate inputs (a single node, all nodes coincident) have no reference edge; every node then
gets canonical coordinates (0, 0), which keeps the features finite.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from .problem import Problem

# Hull vertices are compared in chunks so the all-on-a-circle worst case stays within memory.
_DIAMETER_CHUNK = 2048


@dataclass(frozen=True, eq=False)
class NormalizedGraph:
    """``features[i] = [token_i, x~_i, y~_i]`` for tasks ``0..n-1`` then robots ``n..n+m-1``."""

    features: np.ndarray
    num_tasks: int
    num_robots: int
    origin: np.ndarray  # p_i* in input coordinates
    frame: np.ndarray  # (2, 2): canonical = (p - origin) @ frame
    reference_nodes: tuple[int, int]  # (i*, j*) in the paper's node order

    @property
    def canonical_points(self) -> np.ndarray:
        return np.asarray(self.features[:, 1:])

    def to_canonical(self, points: np.ndarray) -> np.ndarray:
        return np.asarray((np.asarray(points, dtype=np.float64) - self.origin) @ self.frame)


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


#: Points at least this far (relative to the map's extent) inside the polygon of extreme
#: points are dropped before the hull is built; nearer ones are kept, so that rounding in the
#: test can never drop a hull vertex.
_INTERIOR_MARGIN = 1e-9


def _interior_of_extremes(points: np.ndarray) -> np.ndarray:
    """Mask of the points strictly inside the polygon of the extreme points in 8 directions
    (Akl-Toussaint): none of them can be a hull vertex, and on uniform maps they are most
    points, which the Python loop of the monotone chain would otherwise visit one by one."""
    x, y = points[:, 0], points[:, 1]
    keys = (x, x + y, y, y - x, -x, -x - y, -y, x - y)  # counter-clockwise directions
    corners = np.array([int(np.argmax(k)) for k in keys])
    corners = corners[np.concatenate([[True], corners[1:] != corners[:-1]])]
    if len(corners) > 1 and corners[-1] == corners[0]:
        corners = corners[:-1]
    if len(corners) < 3:
        return np.zeros(len(points), dtype=bool)
    polygon = points[corners]
    start, end = polygon, np.roll(polygon, -1, axis=0)
    edge = end - start
    # cross product of each edge with (point - edge start): > 0 left of a CCW edge, inside
    cross = edge[:, None, 0] * (y[None, :] - start[:, None, 1]) - edge[:, None, 1] * (
        x[None, :] - start[:, None, 0]
    )
    extent = float(np.ptp(points, axis=0).max()) or 1.0
    margin = _INTERIOR_MARGIN * extent * np.hypot(edge[:, 0], edge[:, 1])[:, None]
    return np.asarray((cross > margin).all(axis=0))


def convex_hull_indices(points: np.ndarray) -> np.ndarray:
    """Indices of the convex hull's vertices (Andrew's monotone chain, collinear points dropped;
    points deep inside the extreme points' polygon are left out first)."""
    candidates = np.flatnonzero(~_interior_of_extremes(points)) if len(points) > 16 else None
    if candidates is not None:
        return np.asarray(candidates[_monotone_chain(points[candidates])])
    return _monotone_chain(points)


def _monotone_chain(points: np.ndarray) -> np.ndarray:
    order = np.lexsort((points[:, 1], points[:, 0]))
    # One representative per distinct location: duplicates cannot be hull vertices twice.
    keep = np.ones(len(order), dtype=bool)
    keep[1:] = np.any(np.diff(points[order], axis=0) != 0, axis=1)
    order = order[keep]
    if len(order) <= 2:
        return order
    sorted_points = points[order]

    def half(indices: Iterable[int]) -> list[int]:
        chain: list[int] = []
        for k in indices:
            while (
                len(chain) >= 2
                and _cross(sorted_points[chain[-2]], sorted_points[chain[-1]], sorted_points[k])
                <= 0
            ):
                chain.pop()
            chain.append(k)
        return chain

    lower = half(range(len(order)))
    upper = half(range(len(order) - 1, -1, -1))
    return order[np.array(lower[:-1] + upper[:-1], dtype=np.int64)]


def diameter_pairs(
    points: np.ndarray, only_length: bool = False
) -> tuple[list[tuple[int, int]], float]:
    """Every pair ``(i, j)``, ``i < j``, of hull vertices at most ``TIE_TOLERANCE`` (relative)
    shorter than the diameter, in index order, and the diameter's length (eq. 13)."""
    hull = np.sort(convex_hull_indices(points))
    if len(hull) < 2:
        return [], 0.0
    hull_points = points[hull]
    blocks = []
    for start in range(0, len(hull), _DIAMETER_CHUNK):
        block = hull_points[start : start + _DIAMETER_CHUNK]
        blocks.append(
            np.hypot(
                block[:, None, 0] - hull_points[None, :, 0],
                block[:, None, 1] - hull_points[None, :, 1],
            ).max()
        )
    length = float(max(blocks))
    if only_length:
        return [], length
    pairs = []
    for start in range(0, len(hull), _DIAMETER_CHUNK):
        block = hull_points[start : start + _DIAMETER_CHUNK]
        distances = np.hypot(
            block[:, None, 0] - hull_points[None, :, 0], block[:, None, 1] - hull_points[None, :, 1]
        )
        rows, columns = np.nonzero(distances >= length * (1.0 - TIE_TOLERANCE))
        for a, b in zip((rows + start).tolist(), columns.tolist(), strict=True):
            if a < b:
                pairs.append((int(hull[a]), int(hull[b])))
    return sorted(pairs), length


def diameter_pair(points: np.ndarray) -> tuple[int, int, float]:
    """(i, j, |p_j - p_i|) for the farthest pair of points (eq. 13); among pairs tied within
    ``TIE_TOLERANCE`` the one with the lowest indices (the frame itself breaks ties in a
    transform-invariant way, see ``normalize``)."""
    pairs, length = diameter_pairs(points)
    if not pairs:
        return 0, 0, 0.0
    i, j = pairs[0]
    return i, j, length


def robot_tokens(num_robots: int) -> np.ndarray:
    """Eq. 18 for the robot nodes: ``(j + 1) / m``."""
    return np.arange(1, num_robots + 1, dtype=np.float64) / num_robots


#: Two lengths, mean distances or canonical coordinates closer than this (relative to the
#: diameter) are a tie. Transforms of one map differ by ~1e-15; real differences that small
#: do not matter to the policy.
TIE_TOLERANCE = 1e-9


def _frame(points: np.ndarray, origin: int, far: int, length: float, mirror: bool) -> np.ndarray:
    """Eq. 16-17 with the scale fixed: T / |v|^2 = R(-theta) / |v|. Written with the unit vector
    and one division by |v| so that a tiny diameter cannot underflow |v|^2 to 0."""
    unit = (points[far] - points[origin]) / length
    transform = np.array([[unit[0], -unit[1]], [unit[1], unit[0]]]) / length
    return transform @ np.diag([1.0, -1.0]) if mirror else transform


def _candidate_frames(points: np.ndarray) -> list[tuple[int, int, bool]]:
    """(origin, far end, mirrored) of every frame the tie rules allow; empty without a
    usable diameter."""
    pairs, length = diameter_pairs(points)
    # A diameter so short that 1 / length overflows (subnormal) is treated as no diameter.
    if not (length > 0.0 and np.isfinite(1.0 / length)):
        return []
    tolerance = TIE_TOLERANCE * length
    ends = sorted({int(k) for pair in pairs for k in pair})
    mean_distance = {k: float(np.hypot(*(points - points[k]).T).mean()) for k in ends}
    candidates = []
    for a, b in pairs:
        # Eq. 14 (our reading): the denser end, i.e. smaller mean distance, is the origin.
        gap = mean_distance[b] - mean_distance[a]
        origins = (
            [(a, b)] if gap > tolerance else [(b, a)] if gap < -tolerance else [(a, b), (b, a)]
        )
        for origin, far in origins:
            transform = _frame(points, origin, far, length, mirror=False)
            mean_y = float(((points - points[origin]) @ transform)[:, 1].mean())
            mirrors = (
                [False]
                if mean_y > TIE_TOLERANCE
                else [True]
                if mean_y < -TIE_TOLERANCE
                else [False, True]
            )
            candidates += [(origin, far, mirror) for mirror in mirrors]
    return candidates


def _lexicographic_first(points: np.ndarray, frames: list[np.ndarray], origins: list[int]) -> int:
    """Index of the frame whose canonical coordinates are smallest node by node (x, then y),
    comparing within ``TIE_TOLERANCE``; candidates that agree on every node give the same
    features, and the first of them is returned."""
    alive = np.arange(len(frames))
    transforms = np.stack(frames)  # (c, 2, 2)
    anchor = points[np.array(origins)]  # (c, 2)
    for node in range(len(points)):
        if len(alive) == 1:
            break
        coords = np.einsum("cj,cjk->ck", points[node] - anchor[alive], transforms[alive])
        for axis in (0, 1):
            low = coords[:, axis].min()
            keep = coords[:, axis] <= low + TIE_TOLERANCE
            alive, coords = alive[keep], coords[keep]
    return int(alive[0])


def normalize(problem: Problem) -> NormalizedGraph:
    """Eq. 12-19: canonical coordinates and tokens of every node of ``problem``."""
    points = problem.points
    n, m = problem.num_tasks, problem.num_robots
    candidates = _candidate_frames(points)
    if candidates:
        _, length = diameter_pairs(points, only_length=True)
        frames = [_frame(points, o, f, length, mirror) for o, f, mirror in candidates]
        chosen = 0
        if len(candidates) > 1:
            chosen = _lexicographic_first(points, frames, [o for o, _, _ in candidates])
        origin_index, far_index, _ = candidates[chosen]
        transform = frames[chosen]
        canonical = (points - points[origin_index]) @ transform
    else:
        origin_index, far_index = diameter_pair(points)[:2]
        transform = np.zeros((2, 2))
        canonical = np.zeros_like(points)
    tokens = np.concatenate([np.zeros(n), robot_tokens(m)])
    features = np.concatenate([tokens[:, None], canonical], axis=1)
    features.setflags(write=False)
    return NormalizedGraph(
        features=features,
        num_tasks=n,
        num_robots=m,
        origin=points[origin_index].copy(),
        frame=transform,
        reference_nodes=(int(origin_index), int(far_index)),
    )
