"""The immutable problem: robots' depots and task locations, validated once at construction."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .constraints import Constraints, within
from .errors import InvalidProblemError
from .travel import TravelCosts

# Coordinates beyond this magnitude risk overflow in squared distances and sums of tour
# lengths; no planar map in any unit needs more.
MAX_ABS_COORDINATE = 1e15


def _as_points(name: str, values: object, *, allow_empty: bool) -> np.ndarray:
    try:
        array = np.array(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidProblemError(f"{name} must be numeric [x, y] pairs", field=f"/{name}") from exc
    if array.size == 0 and allow_empty:
        array = array.reshape(0, 2)
    if array.ndim != 2 or array.shape[1] != 2:
        raise InvalidProblemError(
            f"{name} must have shape (count, 2), got {array.shape}", field=f"/{name}"
        )
    bad = ~np.isfinite(array).all(axis=1)
    if bad.any():
        index = int(np.flatnonzero(bad)[0])
        raise InvalidProblemError(f"{name}[{index}] is not finite", field=f"/{name}/{index}")
    huge = (np.abs(array) > MAX_ABS_COORDINATE).any(axis=1)
    if huge.any():
        index = int(np.flatnonzero(huge)[0])
        raise InvalidProblemError(
            f"{name}[{index}] exceeds |coordinate| <= {MAX_ABS_COORDINATE:g}",
            field=f"/{name}/{index}",
        )
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Problem:
    """A min-max multiple-TSP instance.

    ``depots[j]`` is where robot ``j`` starts (shape ``(m, 2)``); robots that share a depot
    repeat its coordinates, so single depot, one depot per robot and mixed fleets are the
    same type. ``tasks`` has shape ``(n, 2)``; ``n = 0``, ``n < m`` and coincident points are
    valid problems.

    ``ends[j]`` (default: the depot) is where robot ``j`` must finish, e.g. a charger;
    ``open_tour[j]``: the route ends at its last task (no way back is paid). A route always
    runs start -> its tasks -> end, so in the node costs (``node_distances``) robot ``j``'s
    depot node ``n + j`` is its start when left and its end (or nowhere, at cost 0) when
    entered: an empty route costs the start -> end leg.

    ``costs`` (optional): explicit travel costs (``TravelCosts``), the metric of every length
    when given; the coordinates are then what the policy sees (the request's own, or an
    embedding of the matrix) and never enter a length.

    ``distances`` (optional, with ``costs`` only): a second matrix over the same nodes when
    the travel costs are times (a durations matrix) and route *lengths* are measured apart:
    then tours are ordered and durations computed on ``costs``, while lengths and
    ``max_distance`` use ``distances``.

    ``constraints``: speeds, limits, service times, skills and priorities (``Constraints``;
    the defaults are the paper's problem).
    """

    depots: np.ndarray
    tasks: np.ndarray
    costs: TravelCosts | None
    distances: TravelCosts | None
    ends: np.ndarray
    open_tour: np.ndarray
    constraints: Constraints
    _free_ends: bool

    def __init__(
        self,
        depots: object,
        tasks: object,
        costs: TravelCosts | None = None,
        *,
        ends: object = None,
        open_tour: object = None,
        constraints: Constraints | None = None,
        distances: TravelCosts | None = None,
    ) -> None:
        depots_array = _as_points("depots", depots, allow_empty=False)
        if depots_array.shape[0] == 0:
            raise InvalidProblemError("a problem needs at least one robot", field="/depots")
        tasks_array = _as_points("tasks", tasks, allow_empty=True)
        m, n = len(depots_array), len(tasks_array)
        nodes = m + n
        if costs is not None and len(costs.locations) != nodes:
            raise InvalidProblemError(
                f"travel costs locate {len(costs.locations)} nodes, the problem has {nodes}"
            )
        if distances is not None and (
            costs is None
            or not np.array_equal(distances.locations, costs.locations)
            or not np.array_equal(distances.arrivals, costs.arrivals)
        ):
            raise InvalidProblemError(
                "distances need travel costs over the same node locations and arrivals"
            )
        ends_array = depots_array if ends is None else _as_points("ends", ends, allow_empty=False)
        if ends_array.shape != depots_array.shape:
            raise InvalidProblemError(
                f"ends must have one point per robot ({m}), got {ends_array.shape}", field="/ends"
            )
        open_array = np.zeros(m, dtype=bool) if open_tour is None else np.array(open_tour)
        if open_array.shape != (m,) or open_array.dtype != np.bool_:
            raise InvalidProblemError(f"open_tour must be {m} booleans", field="/open_tour")
        open_array.setflags(write=False)
        if constraints is None:
            constraints = Constraints(m, n)
        elif (constraints.num_robots, constraints.num_tasks) != (m, n):
            raise InvalidProblemError(
                f"constraints are for {constraints.num_robots} robots and "
                f"{constraints.num_tasks} tasks, the problem has {m} and {n}"
            )
        object.__setattr__(self, "depots", depots_array)
        object.__setattr__(self, "tasks", tasks_array)
        object.__setattr__(self, "costs", costs)
        object.__setattr__(self, "distances", distances)
        object.__setattr__(self, "ends", ends_array)
        object.__setattr__(self, "open_tour", open_array)
        object.__setattr__(self, "constraints", constraints)
        # asked on every length and cost lookup: decided once
        object.__setattr__(self, "_free_ends", self._ends_differ())
        if constraints.has_limits and (self.free_ends or distances is not None):
            self._check_legs()

    def _check_legs(self) -> None:
        """A robot whose own start -> end leg breaks its limit has no valid route at all."""
        excesses = self.leg_excesses(self.constraints)
        if excesses:
            robot, name, needed, limit = excesses[0]
            raise InvalidProblemError(
                f"robot {robot}'s start -> end leg alone needs {needed:.6g}, more than its "
                f"{name} of {limit:.6g}",
                field=f"/{name}/{robot}",
            )

    def leg_excesses(self, rules: Constraints) -> list[tuple[int, str, float, float]]:
        """``(robot, "max_distance" | "max_duration", needed, limit)`` for every robot whose
        start -> end leg alone breaks that limit of ``rules``, by robot."""
        nodes = self.num_tasks + np.arange(self.num_robots)
        legs = self.node_distances(nodes, nodes)
        length_legs = legs if self.distances is None else self.distances.between(nodes, nodes)
        found = []
        for name, needed in (("max_distance", length_legs), ("max_duration", legs / rules.speed)):
            limit = getattr(rules, name)
            for robot in np.flatnonzero(~within(needed, limit)).tolist():
                found.append((robot, name, float(needed[robot]), float(limit[robot])))
        return sorted(found)

    @property
    def num_robots(self) -> int:
        return int(self.depots.shape[0])

    @property
    def num_tasks(self) -> int:
        return int(self.tasks.shape[0])

    @property
    def points(self) -> np.ndarray:
        """All nodes in the paper's order: tasks ``0..n-1`` then depots ``n..n+m-1``."""
        return np.concatenate([self.tasks, self.depots], axis=0)

    @property
    def free_ends(self) -> bool:
        """Some robot ends elsewhere than it starts (another end point, or an open tour): the
        costs of a depot node then depend on the direction of travel."""
        return self._free_ends

    def _ends_differ(self) -> bool:
        if self.costs is not None:
            return self.costs.free_ends
        return bool(self.open_tour.any() or not np.array_equal(self.ends, self.depots))

    def with_constraints(self, constraints: Constraints) -> Problem:
        return Problem(
            self.depots,
            self.tasks,
            self.costs,
            ends=self.ends,
            open_tour=self.open_tour,
            constraints=constraints,
            distances=self.distances,
        )

    def transformed(
        self,
        *,
        shift: tuple[float, float] = (0.0, 0.0),
        scale: float = 1.0,
        angle: float = 0.0,
    ) -> Problem:
        """A shifted, scaled and rotated copy (rotation by ``angle`` radians about the origin);
        limits and service times scale with the map, so the copy is the same problem."""
        c, s = np.cos(angle), np.sin(angle)
        rotation = np.array([[c, s], [-s, c]])  # row vectors: p @ rotation rotates by +angle
        offset = np.asarray(shift, dtype=np.float64)

        def move(points: np.ndarray) -> np.ndarray:
            return np.asarray((points @ rotation) * scale + offset)

        costs = self.costs.scaled(scale) if self.costs is not None else None
        distances = self.distances.scaled(scale) if self.distances is not None else None
        return Problem(
            move(self.depots),
            move(self.tasks),
            costs,
            ends=move(self.ends),
            open_tour=self.open_tour,
            constraints=self.constraints.scaled(scale),
            distances=distances,
        )

    def node_distances(self, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        """Travel cost from nodes ``a`` to nodes ``b`` (tasks ``0..n-1``, depots ``n..``):
        the matrix when the problem has one, else the Euclidean distance. A depot node is its
        robot's start as ``a`` and its end as ``b`` (cost 0 into an open tour's end)."""
        if self.costs is not None:
            return self.costs.between(a, b)
        departures, arrivals, closed = self._node_points
        if not self.free_ends:
            delta = departures[np.asarray(a)] - departures[np.asarray(b)]
            return np.asarray(np.hypot(delta[..., 0], delta[..., 1]))
        b_index = np.asarray(b)
        delta = departures[np.asarray(a)] - arrivals[b_index]
        return np.asarray(np.hypot(delta[..., 0], delta[..., 1]) * closed[b_index])

    @cached_property
    def _node_points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(where each node is left, where it is entered, whether entering it costs anything):
        built once, since the search looks costs up thousands of times on large maps."""
        departures = self.points
        arrivals = np.concatenate([self.tasks, self.ends], axis=0)
        closed = ~np.concatenate([np.zeros(self.num_tasks, dtype=bool), self.open_tour])
        return departures, arrivals, closed

    def __repr__(self) -> str:
        return f"Problem(num_robots={self.num_robots}, num_tasks={self.num_tasks})"
