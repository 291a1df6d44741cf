"""Sweep (single depot) and nearest depot with balancing (other fleets).

Both return ``assignment[i]`` = robot of task ``i``; routing is done afterwards by the same
LKH routing as gnPN, so the comparison isolates the allocation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..core.problem import Problem

#: Angles (radians) are compared on this grid, so that points a symmetric layout puts at the
#: same angle stay tied under a shift, scale or rotation of the map (float rounding would
#: otherwise order them differently in each copy); ties go to the lower index, as before.
ANGLE_RESOLUTION = 1e-9
#: A point whose charge middle falls within this (in sectors) below a boundary belongs to the
#: next sector: float noise must not decide a cut that lies exactly on a boundary.
CUT_TOLERANCE = 1e-6


def angle_keys(centre: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, int]:
    """Each point's angle around ``centre`` as an integer on the ANGLE_RESOLUTION grid in
    [0, turn), and ``turn`` (the grid's full circle). A point on the centre has no angle (atan2
    of float noise) and counts as angle 0."""
    delta = points - centre
    distance = np.hypot(delta[:, 0], delta[:, 1])
    at_centre = distance <= ANGLE_RESOLUTION * (float(distance.max()) if len(points) else 1.0)
    angles = np.where(at_centre, 0.0, np.mod(np.arctan2(delta[:, 1], delta[:, 0]), 2 * np.pi))
    turn = int(round(2 * np.pi / ANGLE_RESOLUTION))
    # folded, so that angles on either side of 0 / 2 pi meet
    return np.mod(np.round(angles / ANGLE_RESOLUTION).astype(np.int64), turn), turn


def angular_order(centre: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points by angle around ``centre`` (counter-clockwise), starting after the widest empty
    angle; points at the same angle (to ANGLE_RESOLUTION) by index."""
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    angle_key, turn = angle_keys(centre, points)
    order = np.argsort(angle_key, kind="stable")
    ordered = angle_key[order]
    gaps = np.diff(np.concatenate([ordered, ordered[:1] + turn]))  # exact integers
    start = (int(np.argmax(gaps)) + 1) % len(points)  # first point after the widest gap
    return np.roll(order, -start)


def _sweep_groups(centre: np.ndarray, points: np.ndarray, groups: int) -> np.ndarray:
    """Equal-count angular sectors around ``centre``, starting after the widest empty angle.

    Returns the sector (0..groups-1) of each point; sectors are numbered counter-clockwise.
    """
    count = len(points)
    if count == 0:
        return np.zeros(0, dtype=np.int64)
    order = angular_order(centre, points)
    sectors = np.empty(count, dtype=np.int64)
    # Equal counts: sector k takes positions [k*count/groups, (k+1)*count/groups).
    sectors[order] = (np.arange(count) * groups) // count
    return sectors


def charged_sectors(
    centre: np.ndarray,
    points: np.ndarray,
    groups: int,
    charge: np.ndarray,
    phase: float = 0.0,
) -> np.ndarray:
    """Angular sectors of equal total ``charge`` (one positive weight per point) around
    ``centre``, in the sweep's order: a point goes to the sector where the middle of its
    charge falls on the cumulated charge. Equal charges give the equal-count sweep's sizes;
    a heavy point (far out, sparse) makes its sector narrower.

    ``phase`` (in sectors, 0 <= phase < 1) moves every cut that far back along the cumulated
    charge: the sectors keep their charges, but the first one straddles the sweep's start
    angle (its points at both ends of the order), which decides which neighbours share a robot.
    """
    return phased_charged_sectors(centre, points, groups, charge, [phase])[0]


def phased_charged_sectors(
    centre: np.ndarray,
    points: np.ndarray,
    groups: int,
    charge: np.ndarray,
    phases: Sequence[float],
) -> np.ndarray:
    """(P, count) ``charged_sectors`` at each of the P ``phases``, sorting the points once."""
    count = len(points)
    if count == 0:
        return np.zeros((len(phases), 0), dtype=np.int64)
    charge = np.asarray(charge, dtype=np.float64)
    if charge.shape != (count,) or not np.all(np.isfinite(charge)) or np.any(charge <= 0):
        raise ValueError("charge must hold one finite positive weight per point")
    shifts = np.asarray(phases, dtype=np.float64).reshape(-1, 1)
    if not np.all((shifts >= 0.0) & (shifts < 1.0)):
        raise ValueError("every phase must lie in [0, 1)")
    order = angular_order(centre, points)
    cumulated = np.cumsum(charge[order])
    middle = (cumulated - 0.5 * charge[order]) * groups / cumulated[-1] + CUT_TOLERANCE
    cut = np.floor(middle[None, :] + shifts).astype(np.int64)
    # Without a phase the tolerance may push the last middle onto ``groups``: it stays in the
    # last sector. With one, the points past the last cut wrap into the first sector.
    wrapped = np.where(shifts > 0, cut - groups, groups - 1)
    cut = np.where(cut >= groups, wrapped, cut)
    sectors = np.empty_like(cut)
    sectors[:, order] = cut
    return sectors


def sweep_allocation(problem: Problem) -> np.ndarray:
    """Equal-count angular sweep around the (first) depot; meant for single-depot fleets."""
    return _sweep_groups(problem.depots[0], problem.tasks, problem.num_robots)


def depot_groups(depots: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Distinct depot locations (rows of ``depots``, one per robot) and, for each, the robots
    standing there."""
    if len(depots) == 0:
        return np.zeros((0, 2)), []
    locations, inverse = np.unique(depots, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    return locations, [np.flatnonzero(inverse == g) for g in range(len(locations))]


def nearest_depot_allocation(problem: Problem, slack: float = 1.2) -> np.ndarray:
    """Nearest depot, balanced, then a sweep among the robots that share a depot.

    Balancing: every robot may take at most ``ceil(slack * n / m)`` tasks. Tasks are placed in
    order of regret (how much farther their second-best depot is), each at the nearest depot
    that still has room, so the tasks that matter most get their nearest depot.
    """
    n, m = problem.num_tasks, problem.num_robots
    assignment = np.zeros(n, dtype=np.int64)
    if n == 0:
        return assignment
    locations, members = depot_groups(problem.depots)
    if problem.costs is not None:
        # On a cost matrix "near" is the round trip depot -> task -> depot (one-way aisles).
        depot_nodes = np.array([n + group[0] for group in members])
        tasks = np.arange(n)[:, None]
        distances = problem.node_distances(depot_nodes[None, :], tasks) + problem.node_distances(
            tasks, depot_nodes[None, :]
        )
    else:
        distances = np.hypot(
            problem.tasks[:, None, 0] - locations[None, :, 0],
            problem.tasks[:, None, 1] - locations[None, :, 1],
        )
    per_robot = math.ceil(slack * n / m)
    room = np.array([per_robot * len(group) for group in members], dtype=np.int64)
    ranked = np.argsort(distances, axis=1, kind="stable")
    if len(locations) > 1:
        sorted_d = np.take_along_axis(distances, ranked, axis=1)
        regret = sorted_d[:, 1] - sorted_d[:, 0]
    else:
        regret = np.zeros(n)
    depot_of_task = np.empty(n, dtype=np.int64)
    for task in np.argsort(-regret, kind="stable"):
        for depot in ranked[task]:
            if room[depot] > 0:
                room[depot] -= 1
                depot_of_task[task] = depot
                break
    for depot, robots in enumerate(members):
        tasks = np.flatnonzero(depot_of_task == depot)
        sectors = _sweep_groups(locations[depot], problem.tasks[tasks], len(robots))
        assignment[tasks] = robots[sectors]
    return assignment


def default_allocation(problem: Problem) -> np.ndarray:
    """Sweep when all robots share one depot, nearest depot with balancing otherwise."""
    if (problem.depots == problem.depots[0]).all():
        return sweep_allocation(problem)
    return nearest_depot_allocation(problem)


ALLOCATORS = {
    "sweep": sweep_allocation,
    "nearest-depot": nearest_depot_allocation,
    "baseline": default_allocation,
}
