"""Committed work: tasks already given to a robot, first on its route in their order.

A robot driving to task ``c1`` with ``c2`` promised next must do ``c1, c2`` before anything
else. Instead of teaching every move to leave such a prefix alone, the planner solves the
*rest* of the problem: each robot with committed tasks starts, in the reduced problem, where
its last committed task is, at the earliest time it can leave it (its shift start plus the
committed chain, timed through the windows), with its range and duration limit reduced by
what the chain uses. The reduced problem's plans are exactly the original's plans that begin
with the chains (lengths, durations, windows and shifts add up the same way: a robot that
leaves each stop as early as it can is never later anywhere), so nothing downstream can
remove or reorder a committed task, and ``expand`` puts the chains back in front.

**Shipments and loads.** A chain may hold a shipment's nodes: a delivery needs its pickup
earlier in the same chain (a shipment the robot already carries is, to the core, a pickup at
its start committed first: ``api.mapping`` places it there). A committed pickup whose delivery
is not committed leaves the delivery *pinned*: it stays in the reduced problem as a plain task
of this robot only (a skill column of its own) whose ``delivery`` is the shipment's amount,
i.e. on board from the reduced start and dropped there, which is what it is; it has the highest
priority (goods on board are the last thing to leave undelivered). With ``c`` the chain's load
profile (its plain deliveries and what the robot carries on board at its start, as
``core.segments.load_profile``), ``M`` its peak and ``O`` the pinned amounts, the full route's
load is ``D + c`` along the chain (``D``: the rest's plain deliveries, on board from the start
too) and the reduced route's load plus ``c[-1] - O`` after it. So the reduced robot has
``capacity - (c[-1] - O)`` (what the chain leaves on board for good) and ``start_reserve = M -
c[-1]``: its start load ``D + O`` plus the reserve is ``D + M``, the chain's peak with the
rest's deliveries on board (every later point of the chain is below it). Both bounds together
are exactly the original's (``LoadSegment`` concatenation; tests/core/test_commitments_loads.py
checks it on random instances). A pinned delivery that the reduced plan cannot serve stays on
board to the route's end (``keep_on_board``) and is reported unassigned.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .constraints import MAX_PRIORITY, Constraints, within
from .errors import InvalidProblemError
from .problem import Problem
from .segments import forward_pass, late, load_profile
from .solution import Solution
from .travel import TravelCosts


@dataclass(frozen=True)
class Reduced:
    """The problem without the committed tasks; ``kept[i]``: original index of task ``i``."""

    problem: Problem
    kept: np.ndarray
    chains: tuple[tuple[int, ...], ...]
    #: per pinned delivery (original node index): the robot whose chain picked it up
    pinned: dict[int, int]

    def expand(self, solution: Solution) -> Solution:
        """The original plan: each robot's chain, then its planned route (original indices)."""
        kept = self.kept.tolist()
        return Solution(
            tuple(
                chain + tuple(kept[t] for t in route)
                for chain, route in zip(self.chains, solution.routes, strict=True)
            )
        )

    def to_reduced(self, tasks: Sequence[int]) -> list[int]:
        """Original task indices among the kept ones, as reduced indices (others dropped)."""
        index = {int(t): k for k, t in enumerate(self.kept.tolist())}
        return [index[int(t)] for t in tasks if int(t) in index]


def check_chains(problem: Problem, chains: Sequence[Sequence[int]]) -> None:
    """A task committed twice, an unknown index, a robot without the skills, a delivery
    without its pickup earlier in the same chain, or a chain whose load alone leaves
    ``[0, capacity]``: an error at ``/committed/robot/position`` (``/committed/robot``)."""
    n = problem.num_tasks
    rules = problem.constraints
    if len(chains) != problem.num_robots:
        raise InvalidProblemError(
            f"committed must have one list per robot ({problem.num_robots})", field="/committed"
        )
    owner: dict[int, tuple[int, int]] = {}
    for robot, chain in enumerate(chains):
        for position, task in enumerate(chain):
            pointer = f"/committed/{robot}/{position}"
            if not (0 <= int(task) < n):
                raise InvalidProblemError(f"committed task {task} is unknown", field=pointer)
            if int(task) in owner:
                first = owner[int(task)]
                raise InvalidProblemError(
                    f"task {task} is already committed at /committed/{first[0]}/{first[1]}",
                    field=pointer,
                )
            owner[int(task)] = (robot, position)
            if not rules.allowed[int(task), robot]:
                raise InvalidProblemError(
                    f"robot {robot} lacks a skill committed task {task} needs", field=pointer
                )
    if rules.has_pairs:
        _check_pairs(rules.pair, rules.role, chains, owner)
    if rules.num_dimensions:
        for robot, chain in enumerate(chains):
            if chain and late(_chain_peak(rules, robot, chain), rules.capacity[robot]).any():
                raise InvalidProblemError(
                    f"robot {robot}'s committed work alone carries more than its capacity",
                    field=f"/committed/{robot}",
                    code="committed_over_capacity",
                )


def _check_pairs(
    pair: np.ndarray,
    role: np.ndarray,
    chains: Sequence[Sequence[int]],
    owner: dict[int, tuple[int, int]],
) -> None:
    """Every committed delivery has its pickup earlier in the same chain."""
    for robot, chain in enumerate(chains):
        for position, task in enumerate(chain):
            if role[int(task)] != 2:
                continue
            pointer = f"/committed/{robot}/{position}"
            pickup = int(pair[int(task)])
            if pickup not in owner:
                raise InvalidProblemError(
                    f"committed delivery {task} has no committed (or carried) pickup {pickup}",
                    field=pointer,
                    code="delivery_without_pickup",
                )
            where = owner[pickup]
            if where[0] != robot:
                raise InvalidProblemError(
                    f"committed delivery {task}'s pickup {pickup} is committed to robot "
                    f"{where[0]}: a shipment stays on one robot",
                    field=pointer,
                    code="shipment_split",
                )
            if where[1] > position:
                raise InvalidProblemError(
                    f"committed delivery {task} comes before its pickup {pickup}",
                    field=pointer,
                    code="delivery_before_pickup",
                )


def _chain_profile(rules: Constraints, chain: Sequence[int]) -> np.ndarray:
    """``(len(chain) + 1, D)``: on board along the chain alone (its plain deliveries from the
    start; ``core.segments.load_profile``)."""
    tasks = list(chain)
    return load_profile(
        rules.delivery[tasks], rules.pickup[tasks], rules.amount[tasks], rules.role[tasks]
    )


def _chain_peak(rules: Constraints, robot: int, chain: Sequence[int]) -> np.ndarray:
    """The most on board anywhere on the chain, the robot's own start reserve counted."""
    profile = _chain_profile(rules, chain)
    return np.asarray(np.maximum(profile.max(axis=0), profile[0] + rules.start_reserve[robot]))


def keep_on_board(problem: Problem, deliveries: Sequence[int]) -> Problem:
    """The problem in which the shipments of ``deliveries`` (delivery nodes) are never
    dropped: each pickup node becomes a plain task that loads the amount for good (a plain
    pickup) and the delivery node a plain task that carries nothing (left out of every plan
    and reported unassigned). A committed pickup whose delivery cannot be planned."""
    rules = problem.constraints
    if not deliveries:
        return problem
    pair = rules.pair.copy()
    pickup = rules.pickup.copy()
    amount = rules.amount.copy()
    for delivery in deliveries:
        start = int(pair[delivery])
        pickup[start] = amount[start]
        amount[[start, delivery]] = 0.0
        pair[[start, delivery]] = -1
    return problem.with_constraints(rules.replaced(pair=pair, pickup=pickup, amount=amount))


def reduce(
    problem: Problem, chains: Sequence[Sequence[int]], left_out: Sequence[int] = ()
) -> Reduced:
    """See the module docstring; the chains must pass ``check_chains``. A chain that misses a
    window or breaks its robot's shift or limits is an error at its pointer. ``left_out``:
    tasks kept out of the reduced problem too (deliveries ``keep_on_board`` gave up)."""
    check_chains(problem, chains)
    n, m = problem.num_tasks, problem.num_robots
    rules = problem.constraints
    fixed = tuple(tuple(int(t) for t in chain) for chain in chains)
    committed = np.zeros(n, dtype=bool)
    for chain in fixed:
        committed[list(chain)] = True
    outside = committed.copy()
    outside[list(left_out)] = True
    kept = np.flatnonzero(~outside)
    pinned = {
        int(rules.pair[task]): robot
        for robot, chain in enumerate(fixed)
        for task in chain
        if rules.role[task] == 1 and not committed[int(rules.pair[task])]
    }
    capacity = rules.capacity.copy()
    reserve = rules.start_reserve.copy()
    starts = problem.depots.copy()
    start_nodes = n + np.arange(m)  # node whose location each robot leaves from
    shift = rules.shift.copy()
    max_distance = rules.max_distance.copy()
    max_duration = rules.max_duration.copy()
    for robot, chain in enumerate(fixed):
        if not chain:
            continue
        path = np.array([n + robot, *chain], dtype=np.int64)
        legs = problem.node_distances(path[:-1], path[1:])
        lengths = (
            legs if problem.distances is None else problem.distances.between(path[:-1], path[1:])
        )
        times = np.concatenate([legs * rules.inverse_speed[robot], [0.0]])
        tasks = np.asarray(chain, dtype=np.int64)
        _, _, leave, missed = forward_pass(
            times, rules.service_time[tasks], rules.time_windows, tasks, float(shift[robot, 0])
        )
        if missed:
            raise InvalidProblemError(
                f"robot {robot} cannot start committed task {chain[missed[0]]} inside one of "
                "its windows",
                field=f"/committed/{robot}/{missed[0]}",
            )
        used_time = leave - float(shift[robot, 0])
        used_length = float(lengths.sum())
        if not within(leave, shift[robot, 1]) or not within(used_time, max_duration[robot]):
            raise InvalidProblemError(
                f"robot {robot}'s committed tasks alone end its shift or duration limit",
                field=f"/committed/{robot}",
            )
        if not within(used_length, max_distance[robot]):
            raise InvalidProblemError(
                f"robot {robot}'s committed tasks alone exceed its max_distance",
                field=f"/committed/{robot}",
            )
        last = chain[-1]
        starts[robot] = problem.tasks[last]
        start_nodes[robot] = last
        shift[robot, 0] = leave
        # what is left of the limits (a hair above 0 when the chain used them up exactly)
        tiny = np.finfo(np.float64).tiny
        max_distance[robot] = max(max_distance[robot] - used_length, tiny)
        max_duration[robot] = max(max_duration[robot] - used_time, tiny)
        if rules.num_dimensions:
            # the module docstring: what the chain leaves on board for good, and its peak
            # above what it leaves
            left = _chain_profile(rules, chain)[-1]
            dropped_later = sum(
                (rules.amount[d] for d, j in pinned.items() if j == robot),
                np.zeros(rules.num_dimensions),
            )
            capacity[robot] = np.maximum(capacity[robot] - (left - dropped_later), 0.0)
            reserve[robot] = np.maximum(_chain_peak(rules, robot, chain) - left, 0.0)
    every_window = rules.window_lists()
    window_rows = [every_window[task] for task in kept.tolist()]
    robot_skills, task_skills = _pinning(rules, kept, pinned)
    reduced_rules = type(rules)(
        m,
        len(kept),
        speed=rules.speed,
        max_distance=max_distance,
        max_duration=max_duration,
        robot_skills=robot_skills,
        service_time=rules.service_time[kept],
        task_skills=task_skills,
        priority=_pinned_first(rules, kept, pinned),
        time_windows=window_rows if rules.has_windows else None,
        shift=shift,
        previous_robot=rules.previous_robot[kept],
        reassignment_cost=rules.reassignment_cost,
        **_reduced_loads(rules, kept, pinned, capacity, reserve),
    )
    nodes = np.concatenate([kept, start_nodes])

    def moved(costs: TravelCosts | None) -> TravelCosts | None:
        if costs is None:
            return None
        arrivals = np.concatenate([costs.arrivals[kept], costs.arrivals[n:]])
        return TravelCosts(costs.matrix, costs.locations[nodes], arrivals)

    reduced = Problem(
        starts,
        problem.tasks[kept],
        moved(problem.costs),
        ends=problem.ends,
        open_tour=problem.open_tour,
        constraints=reduced_rules,
        distances=moved(problem.distances),
    )
    return Reduced(reduced, kept, fixed, pinned)


def _pinned_first(rules: Constraints, kept: np.ndarray, pinned: dict[int, int]) -> np.ndarray:
    """Priorities of the reduced problem: a pinned delivery's goods are on board, so it is
    the last to be left out (``MAX_PRIORITY``) whatever the request's priorities."""
    priority = rules.priority[kept].copy()
    if pinned:
        position = {int(t): k for k, t in enumerate(kept.tolist())}
        priority[[position[task] for task in pinned]] = MAX_PRIORITY
    return np.asarray(priority)


def _pinning(
    rules: Constraints, kept: np.ndarray, pinned: dict[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Skills of the reduced problem: the original columns, plus one column per robot that
    has pinned deliveries, which only that robot has and only its pinned deliveries need."""
    robot_skills, task_skills = rules.robot_skills, rules.task_skills[kept]
    owners = sorted(set(pinned.values()))
    if not owners:
        return robot_skills, task_skills
    own_robot = np.zeros((rules.num_robots, len(owners)), dtype=bool)
    own_task = np.zeros((len(kept), len(owners)), dtype=bool)
    position = {int(t): k for k, t in enumerate(kept.tolist())}
    for column, robot in enumerate(owners):
        own_robot[robot, column] = True
    for delivery, robot in pinned.items():
        own_task[position[delivery], owners.index(robot)] = True
    return np.hstack([robot_skills, own_robot]), np.hstack([task_skills, own_task])


def _reduced_loads(
    rules: Constraints,
    kept: np.ndarray,
    pinned: dict[int, int],
    capacity: np.ndarray,
    reserve: np.ndarray,
) -> dict[str, np.ndarray]:
    """The load fields of the reduced problem: pairs renumbered, a pinned delivery as a plain
    task that drops the shipment's amount (on board from the start), the reduced capacity
    and start reserve (module docstring)."""
    if not (rules.num_dimensions or rules.has_pairs):
        return {}
    position = np.full(rules.num_tasks, -1, dtype=np.int64)
    position[kept] = np.arange(len(kept))
    partner = rules.pair[kept]
    pair = np.where(partner >= 0, position[np.maximum(partner, 0)], -1)
    delivery = rules.delivery[kept].copy()
    amount = rules.amount[kept].copy()
    for task in pinned:
        delivery[position[task]] = rules.amount[task]
        amount[position[task]] = 0.0
    return {
        "capacity": capacity,
        "delivery": delivery,
        "pickup": rules.pickup[kept],
        "amount": amount,
        "pair": pair,
        "start_reserve": reserve,
    }
