"""Graph normalization (paper section 4.2, eq. 12-19).

Every node (tasks first, then one node per robot at its depot, the paper's order) is mapped to
a canonical frame that does not depend on where the map lies, how large it is or how it is
turned:

* reference edge (eq. 13): the longest edge of the complete graph, i.e. the diameter of the
  point set. It is found on the convex hull (the diameter's ends are hull vertices), so the
  cost is O(N log N + H^2) instead of the O(N^2) of the full cost matrix (eq. 12).
* reference node (eq. 14, garbled in print). Our reading: of the two ends of the reference
  edge, the origin ``i*`` is the one with the higher *aggregation density*, i.e. the smaller
  mean distance to all nodes; the other end is ``j*``. Exact ties fall to the lower index.
* eq. 15-17 with the scale fixed. As printed, eq. 17 divides ``(p - p_i*) T`` by ``|v|`` once,
  but ``T`` already carries a factor ``|v|``, so the result still scales with the map. We
  divide by ``|v|^2``: ``p~ = (p - p_i*) T / |v|^2``, which sends ``p_i*`` to (0, 0) and
  ``p_j*`` to (1, 0) and is invariant to shift, positive scale and rotation (property tests).
* reflection, beyond the paper: a mirrored map would give the mirrored frame (y -> -y). We
  pick the mirror image whose nodes' mean y is >= 0, so mirrored maps also get identical
  features, except maps whose mean y is exactly 0 in the frame (symmetric about the
  reference edge), where the sign is left as it comes.
* robot tokens (eq. 18): 0 for tasks, ``(j + 1) / m`` for robot ``j`` (0-based), so robots
  that share a depot are still distinguishable.

Degenerate inputs (a single node, all nodes coincident) have no reference edge; every node then
gets canonical coordinates (0, 0), which keeps the features finite.
"""

from __future__ import annotations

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
        return self.features[:, 1:]

    def to_canonical(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points, dtype=np.float64) - self.origin) @ self.frame


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def convex_hull_indices(points: np.ndarray) -> np.ndarray:
    """Indices of the convex hull's vertices (Andrew's monotone chain, collinear points dropped)."""
    order = np.lexsort((points[:, 1], points[:, 0]))
    # One representative per distinct location: duplicates cannot be hull vertices twice.
    keep = np.ones(len(order), dtype=bool)
    keep[1:] = np.any(np.diff(points[order], axis=0) != 0, axis=1)
    order = order[keep]
    if len(order) <= 2:
        return order
    sorted_points = points[order]

    def half(indices):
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


def diameter_pair(points: np.ndarray) -> tuple[int, int, float]:
    """(i, j, |p_j - p_i|) for the farthest pair of points (eq. 13), lowest indices on ties."""
    hull = np.sort(convex_hull_indices(points))
    if len(hull) < 2:
        return 0, 0, 0.0
    best = (-1.0, 0, 0)
    hull_points = points[hull]
    for start in range(0, len(hull), _DIAMETER_CHUNK):
        block = hull_points[start : start + _DIAMETER_CHUNK]
        distances = np.hypot(
            block[:, None, 0] - hull_points[None, :, 0], block[:, None, 1] - hull_points[None, :, 1]
        )
        flat = int(np.argmax(distances))
        a, b = divmod(flat, len(hull))
        if distances[a, b] > best[0]:
            best = (float(distances[a, b]), start + a, b)
    length, a, b = best
    i, j = sorted((int(hull[a]), int(hull[b])))
    return i, j, length


def robot_tokens(num_robots: int) -> np.ndarray:
    """Eq. 18 for the robot nodes: ``(j + 1) / m``."""
    return np.arange(1, num_robots + 1, dtype=np.float64) / num_robots


def normalize(problem: Problem) -> NormalizedGraph:
    """Eq. 12-19: canonical coordinates and tokens of every node of ``problem``."""
    points = problem.points
    n, m = problem.num_tasks, problem.num_robots
    first, second, length = diameter_pair(points)
    # A diameter so short that 1 / length overflows (subnormal) is treated as no diameter.
    if length > 0.0 and np.isfinite(1.0 / length):
        mean_first = np.hypot(*(points - points[first]).T).mean()
        mean_second = np.hypot(*(points - points[second]).T).mean()
        # Eq. 14 (our reading): the denser end, i.e. smaller mean distance, is the origin.
        origin_index, far_index = (second, first) if mean_second < mean_first else (first, second)
        v = points[far_index] - points[origin_index]
        # Eq. 16-17 with the scale fixed: T / |v|^2 = R(-theta) / |v|. Written with the unit
        # vector and one division by |v| so that a tiny diameter cannot underflow |v|^2 to 0.
        unit = v / length
        transform = np.array([[unit[0], -unit[1]], [unit[1], unit[0]]]) / length
        canonical = (points - points[origin_index]) @ transform
        if canonical[:, 1].mean() < 0.0:
            transform = transform @ np.diag([1.0, -1.0])
            canonical[:, 1] = -canonical[:, 1]
    else:
        origin_index, far_index = first, second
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
