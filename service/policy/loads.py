"""The decoder's capacity mask: allocations that keep the load conditions that are cheap to
check, and both nodes of a shipment on one robot.

Which robot a task can still go to depends on what the robot holds already, so unlike the
skill mask (``fleet.skill_mask``) this one cannot sit in the network's logits, whose tasks
are decoded all at once; it is applied to each allocation the decoder returns, as
``decoding.compatible`` applies the skills. The conditions, necessary for any route of the
robot (``core.constraints``: the load on board never exceeds the capacity):

* the plain tasks' deliveries summed fit the capacity in every dimension (all of them are on
  board at the start);
* their pickups summed fit it (all of them are on board at the end);
* a shipment's amount fits it (it is on board between its two nodes).

Units (a plain task, or a shipment: its pickup node with its delivery node) keep the robot the
allocation gives them (a shipment: its pickup's) in decreasing order of the decoder's
confidence in that robot, as long as it has room; a unit that finds no room there goes to the
most probable robot, among those with room and allowed by the skills, the nearest one
(canonical frame) where the decoder gives none of them a finite probability. A unit that no
robot has room for is left where the allocation put it, and does not count against that
robot's room: the fallback of the skill mask, whose task no robot may serve keeps every robot
(the pair-aware insertion leaves it out, or puts it where it fits, and says why).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.constraints import within
from ..core.normalize import NormalizedGraph
from ..core.problem import Problem
from .fleet import carried

#: The decoder's confidences are compared on this grid (log-probability), so that units a
#: symmetric layout makes equally certain keep their index order in a transformed copy,
#: whose forward pass rounds them differently (float32).
CONFIDENCE_RESOLUTION = 1e-4


@dataclass(frozen=True)
class CapacityFit:
    """A capacity-fitted allocation (node per task) and the tasks that fitted nowhere."""

    allocation: np.ndarray
    fallback: np.ndarray  # (n,) bool: both nodes of a unit that no robot had room for


def needs_fitting(problem: Problem) -> bool:
    """Some capacity can bind, or some tasks are shipments (their nodes go together)."""
    return problem.constraints.loaded


def capacity_fit(
    problem: Problem,
    allocation: np.ndarray,
    log_probs: np.ndarray,
    graph: NormalizedGraph,
    allowed: np.ndarray | None = None,
) -> CapacityFit:
    """``allocation`` (robot per node) fitted to the capacity conditions (module docstring);
    ``log_probs`` (n, >= m) the decoder's, ``allowed`` (n, m) the skill mask."""
    rules = problem.constraints
    n, m = problem.num_tasks, problem.num_robots
    result = np.asarray(allocation, dtype=np.int64).copy()
    fallback = np.zeros(n, dtype=bool)
    if n == 0:
        return CapacityFit(result, fallback)
    values = np.asarray(log_probs, dtype=np.float64)[:, :m]
    role = rules.role
    units = np.flatnonzero(role != 2)
    partner = np.where(rules.pair[units] >= 0, rules.pair[units], units)
    shipment = role[units] == 1
    result[partner] = result[units]  # a shipment goes where its pickup goes
    # per unit and robot: the decoder's log-probability (a shipment: both nodes')
    scores = values[units] + np.where(shipment[:, None], values[partner], 0.0)
    if allowed is not None:
        scores = np.where(allowed[units], scores, -np.inf)
    if rules.num_dimensions == 0:
        return CapacityFit(result, fallback)
    drop, load = carried(problem)
    capacity = rules.capacity  # (m, D)
    unit_drop = np.where(shipment[:, None], 0.0, drop[units])
    unit_load = np.where(shipment[:, None], 0.0, load[units])
    amount = np.where(shipment[:, None], rules.amount[units], 0.0)
    dropped = np.zeros_like(capacity)  # plain deliveries held so far, per robot
    loaded = np.zeros_like(capacity)  # plain pickups held so far

    def room(u: int) -> np.ndarray:
        """(m,) the robots that can still take unit ``u``."""
        fits = within(dropped + unit_drop[u], capacity).all(axis=1)
        fits &= within(loaded + unit_load[u], capacity).all(axis=1)
        fits &= within(amount[u][None, :], capacity).all(axis=1)
        if allowed is not None:
            fits &= allowed[units[u]]
        return np.asarray(fits, dtype=bool)

    def commit(u: int, robot: int) -> None:
        dropped[robot] += unit_drop[u]
        loaded[robot] += unit_load[u]
        result[units[u]] = result[partner[u]] = robot

    chosen = result[units]
    confidence = scores[np.arange(len(units)), chosen]
    confidence = np.where(
        np.isfinite(confidence),
        np.round(confidence / CONFIDENCE_RESOLUTION) * CONFIDENCE_RESOLUTION,
        -np.inf,
    )
    order = np.lexsort((np.arange(len(units)), -confidence))  # most confident first
    homeless = []
    for u in order.tolist():
        if room(u)[chosen[u]]:
            commit(u, int(chosen[u]))
        else:
            homeless.append(u)
    points = graph.canonical_points
    for u in homeless:
        fits = room(u)
        if not fits.any():
            fallback[units[u]] = fallback[partner[u]] = True
            continue
        options = np.where(fits, scores[u], -np.inf)
        if np.isfinite(options.max()):
            robot = int(options.argmax())
        else:
            distance = np.hypot(*(points[n:] - points[units[u]]).T)
            robot = int(np.where(fits, -distance, -np.inf).argmax())
        commit(u, robot)
    return CapacityFit(result, fallback)


def held_loads(problem: Problem, allocation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m, D) per robot the plain deliveries and the plain pickups it holds under
    ``allocation`` (the sums the capacity mask keeps within the capacity)."""
    rules = problem.constraints
    drop, load = carried(problem)
    plain = rules.role == 0
    m, dims = problem.num_robots, rules.num_dimensions
    dropped, loaded = np.zeros((m, dims)), np.zeros((m, dims))
    np.add.at(dropped, allocation[plain], drop[plain])
    np.add.at(loaded, allocation[plain], load[plain])
    return dropped, loaded
