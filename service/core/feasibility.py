"""Hard constraints of a plan, and why a task was left out.

``violations`` lists what a solution breaks (a task on a robot without its skills, a route
over its robot's distance or duration limit); every answer the service returns has none.
``solo_feasible`` says which robot could serve each task on its own (start -> task -> end
within its limits); ``unassigned_reasons`` turns it into the stable codes of the API:

* ``no_skilled_robot``: no robot has every skill the task needs;
* ``unreachable``: some robots have the skills, but none can serve the task alone within its
  limits (the task is out of range whatever else happens);
* ``time_window``: no skilled robot can start it inside one of its windows (it reaches the
  task after the last window closes, even leaving at the start of its shift and going
  straight there);
* ``shift_ended``: a skilled robot can start it in a window, but none can then reach its end
  before its shift ends;
* ``over_capacity``: what it puts on board (a plain task's delivery or pickup, a shipment's
  amount) is more than every skilled robot's capacity in some dimension;
* ``capacity_exhausted``: a robot could serve it alone, but the limits (and windows, shifts
  and capacities) leave no room once the tasks that were kept (higher priorities first) are
  placed.

A shipment is left out whole: both of its nodes get one code, the first of its pickup's and
its delivery's that is not ``capacity_exhausted`` (else that), and a pair whose nodes fit a
robot one by one but not together, pickup then delivery, on any robot is ``unreachable``
(``time_window`` with windows or shifts).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from .constraints import within
from .problem import Problem
from .segments import earliest_service_start, late
from .solution import Solution


class UnassignedCode(StrEnum):
    UNREACHABLE = "unreachable"
    OVER_CAPACITY = "over_capacity"
    NO_SKILLED_ROBOT = "no_skilled_robot"
    CAPACITY_EXHAUSTED = "capacity_exhausted"
    TIME_WINDOW = "time_window"
    SHIFT_ENDED = "shift_ended"


@dataclass(frozen=True)
class Unassigned:
    task: int
    code: UnassignedCode
    detail: str


def solo_costs(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """``(length, duration)``, each ``(n, m)``: robot ``j`` serving only task ``i``."""
    n, m = problem.num_tasks, problem.num_robots
    tasks = np.arange(n)[:, None]
    depots = n + np.arange(m)[None, :]
    travel = problem.node_distances(depots, tasks) + problem.node_distances(tasks, depots)
    length = travel
    if problem.distances is not None:
        length = problem.distances.between(depots, tasks) + problem.distances.between(tasks, depots)
    rules = problem.constraints
    duration = travel / rules.speed[None, :] + rules.service_time[:, None]
    return np.asarray(length), np.asarray(duration)


def solo_times(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """``(service_start, end)``, each ``(n, m)``: robot ``j`` leaving at the start of its shift
    for task ``i`` alone (inf where it arrives after the task's last window)."""
    n, m = problem.num_tasks, problem.num_robots
    rules = problem.constraints
    tasks = np.arange(n)[:, None]
    depots = n + np.arange(m)[None, :]
    inverse = rules.inverse_speed[None, :]
    arrival = rules.shift[None, :, 0] + problem.node_distances(depots, tasks) * inverse
    start = earliest_service_start(rules.time_windows, np.repeat(tasks, m, axis=1), arrival)
    end = start + rules.service_time[:, None] + problem.node_distances(tasks, depots) * inverse
    return np.asarray(start), np.asarray(end)


def solo_feasible(problem: Problem) -> np.ndarray:
    """``(n, m)`` bool: robot ``j`` has task ``i``'s skills and can serve it alone in its limits
    (and, with windows or shifts, inside a window and its shift; with loads, in its
    capacity)."""
    rules = problem.constraints
    allowed = rules.allowed
    if rules.num_dimensions:
        allowed = allowed & ~over_capacity(problem)
    if not (rules.has_limits or rules.timed) or problem.num_tasks == 0:
        return allowed
    length, duration = solo_costs(problem)
    if rules.timed:
        start, end = solo_times(problem)
        # on shift: the duration bound counts from the shift's start
        duration = end - rules.shift[None, :, 0]
        timely = np.isfinite(start) & ~late(end, rules.shift[None, :, 1])
        allowed = allowed & timely
    fits = within(length, rules.max_distance[None, :]) & within(
        duration, rules.max_duration[None, :]
    )
    return np.asarray(allowed & fits)


def violations(problem: Problem, solution: Solution) -> list[str]:
    """What the solution breaks, one line per broken rule (empty: a valid plan)."""
    rules = problem.constraints
    found: list[str] = solution.load_violations(problem) if rules.loaded else []
    lengths = solution.lengths(problem)
    durations = solution.durations(problem)
    for robot, route in enumerate(solution.routes):
        if rules.has_skills:
            bad = [task for task in route if not rules.allowed[task, robot]]
            if bad:
                found.append(f"robot {robot} lacks skills for tasks {bad[:10]}")
        if not within(lengths[robot], rules.max_distance[robot]):
            found.append(
                f"robot {robot} travels {lengths[robot]:.6g} > max_distance "
                f"{rules.max_distance[robot]:.6g}"
            )
        if not within(durations[robot], rules.max_duration[robot]):
            found.append(
                f"robot {robot} needs {durations[robot]:.6g} > max_duration "
                f"{rules.max_duration[robot]:.6g}"
            )
    if rules.timed:
        for robot, schedule in enumerate(solution.schedules(problem)):
            route = solution.routes[robot]
            if schedule.missed:
                tasks = [route[k] for k in schedule.missed]
                found.append(f"robot {robot} misses the windows of tasks {tasks[:10]}")
            if schedule.overtime:
                found.append(
                    f"robot {robot} ends at {schedule.end_time:.6g}, after its shift ends at "
                    f"{rules.shift[robot, 1]:.6g}"
                )
    return found


def over_capacity(problem: Problem) -> np.ndarray:
    """``(n, m)`` bool: what task ``i`` puts on board alone exceeds robot ``j``'s capacity in
    some dimension, a delivery beside the room the robot's start keeps (``start_reserve``;
    all False without load dimensions)."""
    rules = problem.constraints
    carried = np.maximum(rules.pickup, rules.amount)[:, None, :]
    at_start = rules.delivery[:, None, :] + rules.start_reserve[None, :, :]
    most = np.maximum(carried, at_start)
    return np.asarray(late(most, rules.capacity[None, :, :]).any(axis=2))


def pair_solo_feasible(problem: Problem, pickup: int) -> bool:
    """Some robot can serve the shipment whose pickup node is ``pickup`` alone: start ->
    pickup -> delivery -> end within its skills, limits, windows, shift and capacity."""
    rules = problem.constraints
    route = (pickup, int(rules.pair[pickup]))
    for robot in np.flatnonzero(rules.allowed[pickup]).tolist():
        routes: list[tuple[int, ...]] = [() for _ in range(problem.num_robots)]
        routes[robot] = route
        if not violations(problem, Solution(tuple(routes))):
            return True
    return False


def unassigned_reasons(problem: Problem, tasks: np.ndarray) -> list[Unassigned]:
    """The code and a human-readable detail for each left-out task (both nodes of a shipment
    the same, see the module docstring)."""
    tasks = np.asarray(tasks, dtype=np.int64)
    if len(tasks) == 0:
        return []
    reasons = {reason.task: reason for reason in _task_reasons(problem, tasks)}
    rules = problem.constraints
    if rules.has_pairs:
        exhausted = UnassignedCode.CAPACITY_EXHAUSTED
        for task in tasks.tolist():
            if rules.role[task] != 1:
                continue
            drop = int(rules.pair[task])
            own = reasons[task]
            other = reasons.get(drop) or _task_reasons(problem, np.array([drop]))[0]
            chosen = own if own.code != exhausted or other.code == exhausted else other
            if chosen.code == exhausted and not pair_solo_feasible(problem, task):
                code = UnassignedCode.TIME_WINDOW if rules.timed else UnassignedCode.UNREACHABLE
                chosen = Unassigned(
                    task,
                    code,
                    "no robot can serve the shipment alone, pickup then delivery, within its "
                    "limits" + (", windows and shift" if rules.timed else ""),
                )
            for node in (task, drop):
                if node in reasons:
                    reasons[node] = Unassigned(node, chosen.code, chosen.detail)
    return [reasons[task] for task in tasks.tolist()]


def _task_reasons(problem: Problem, tasks: np.ndarray) -> list[Unassigned]:
    """Each task's code on its own (``unassigned_reasons`` before shipments are joined)."""
    rules = problem.constraints
    feasible = solo_feasible(problem)
    travel, duration = solo_costs(problem) if rules.has_limits else (None, None)
    starts, ends = solo_times(problem) if rules.timed else (None, None)
    too_big = over_capacity(problem) if rules.num_dimensions else None
    reasons = []
    for task in tasks.tolist():
        skilled = np.flatnonzero(rules.allowed[task])
        if len(skilled) == 0:
            code, detail = UnassignedCode.NO_SKILLED_ROBOT, "no robot has every skill it needs"
        elif too_big is not None and too_big[task, skilled].all():
            code = UnassignedCode.OVER_CAPACITY
            detail = (
                "what it puts on board exceeds the capacity of every robot that has its "
                "skills in some dimension"
            )
            if rules.start_reserve[skilled].any():
                detail += " (beside what their committed work and carried goods hold)"
        elif starts is not None and not np.isfinite(starts[task, skilled]).any():
            code = UnassignedCode.TIME_WINDOW
            detail = (
                "no skilled robot can start it inside one of its windows: each one arrives "
                "after the last window closes, even leaving at the start of its shift"
            )
        elif (
            starts is not None
            and ends is not None
            and late(ends[task, skilled], rules.shift[skilled, 1]).all()
        ):
            best = int(skilled[np.argmin(ends[task, skilled])])
            code = UnassignedCode.SHIFT_ENDED
            detail = (
                f"a skilled robot can start it inside a window, but none can then reach its "
                f"end before its shift ends (the earliest, index {best}, at "
                f"{ends[task, best]:.6g}; its shift ends at {rules.shift[best, 1]:.6g})"
            )
        elif not feasible[task].any() and travel is not None:
            assert travel is not None and duration is not None
            best = int(skilled[np.argmin(travel[task, skilled])])
            code = UnassignedCode.UNREACHABLE
            detail = (
                f"no robot can serve it alone within its limits (the closest skilled robot, "
                f"index {best}, needs distance {travel[task, best]:.6g} and duration "
                f"{duration[task, best]:.6g}; its limits are {rules.max_distance[best]:.6g} "
                f"and {rules.max_duration[best]:.6g})"
            )
        elif not feasible[task].any():
            code = UnassignedCode.SHIFT_ENDED
            detail = "no skilled robot can serve it inside a window and its shift"
        else:
            code = UnassignedCode.CAPACITY_EXHAUSTED
            rule = "limits, windows and shifts" if rules.timed else "limits"
            if rules.loaded:
                rule += ", capacities and shipments"
            detail = (
                f"{int(feasible[task].sum())} robot(s) could serve it alone, but their {rule} "
                f"leave no room once the tasks kept (priority {int(rules.priority[task])} and "
                f"higher first) are placed"
            )
        reasons.append(Unassigned(task, code, detail))
    return reasons
