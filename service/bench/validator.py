"""An independent check of a plan: every number recomputed from the raw problem data.

Shipments (``check_shipments``): loads, pairing and precedence recomputed from the raw request
body itself (section at the end of the module).

The benchmark scores with the core's ``Solution.lengths`` / ``durations``; this module does
not trust them. From the coordinates (or the travel-cost matrix, indexed directly) it walks
every route in plain Python, start -> tasks -> end (no return leg for an open tour), and
recomputes its length, its duration (length / speed + the service times of its tasks) and
the time each task is reached. It then checks the rules: each task visited at most once
(exactly once where the problem has no limit and no skill), the robot's skills, the distance
and duration limits (relative tolerance ``TOLERANCE``), and, when the method claimed them,
its lengths, durations and arrival times. Nothing here calls ``Solution.lengths`` /
``durations`` / ``arrival_times`` or ``service.core.feasibility``.

With time windows or shifts it also times every route from the raw windows, in plain
Python and without ``service.core.segments``: the robot leaves at the route's claimed start
time (else at the start of its shift; never before it), reaches each task, waits for the
first window that is still open and serves it, and reaches its end; every missed window,
every end after the shift, and every claimed service start, arrival and end that differs
from the recomputed one is a violation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core import Problem, Solution

#: Relative tolerance of every comparison: limits, and claimed against recomputed values.
TOLERANCE = 1e-9


@dataclass(frozen=True)
class Measured:
    """What the routes measure, recomputed: per robot its length, duration and the time each
    of its tasks is reached (time 0: the route's start, before the task's own service)."""

    lengths: tuple[float, ...]
    durations: tuple[float, ...]
    arrivals: tuple[tuple[float, ...], ...]
    unassigned: tuple[int, ...]
    #: with windows or shifts: per route its start and end time and each stop's service start
    start_times: tuple[float, ...] = ()
    end_times: tuple[float, ...] = ()
    service_starts: tuple[tuple[float, ...], ...] = ()
    #: "robot r: ..." lines for missed windows and ends after the shift
    late: tuple[str, ...] = ()

    @property
    def makespan(self) -> float:
        return max(self.end_times or self.durations, default=0.0)


@dataclass(frozen=True)
class Verdict:
    """``violations``: one line per broken rule (empty: the plan passes); ``measured``: None
    when the routes are malformed (wrong number of routes, unknown task indices)."""

    violations: tuple[str, ...]
    measured: Measured | None

    @property
    def passed(self) -> bool:
        return not self.violations


def _close(claimed: float, actual: float) -> bool:
    return abs(float(claimed) - actual) <= TOLERANCE * max(1.0, abs(actual))


def _within(value: float, limit: float) -> bool:
    return math.isinf(limit) or value <= limit * (1.0 + TOLERANCE)


class _Legs:
    """Travel cost of one leg, from the problem's raw data: Euclidean between coordinates
    (start = the depot, end = ``ends``, nothing into an open tour's end) or the matrix entry
    between the nodes' locations (``arrivals`` for where a route ends; -1: nowhere)."""

    def __init__(self, problem: Problem) -> None:
        self.n = problem.num_tasks
        self.costs = problem.costs
        if self.costs is not None:
            self.matrix = self.costs.matrix
            self.leave = [int(v) for v in self.costs.locations]
            self.enter = [int(v) for v in self.costs.arrivals]
        else:
            self.tasks = [(float(x), float(y)) for x, y in problem.tasks]
            self.starts = [(float(x), float(y)) for x, y in problem.depots]
            self.ends = [(float(x), float(y)) for x, y in problem.ends]
            self.open = [bool(v) for v in problem.open_tour]

    def route(self, robot: int, route: Sequence[int]) -> list[float]:
        """The legs start -> route[0] -> ... -> route[-1] -> end (one leg for no task)."""
        if self.costs is not None:
            nodes = [self.n + robot, *route]
            legs = [float(self.matrix[self.leave[a], self.enter[b]]) for a, b in zip(nodes, route)]
            entered = self.enter[self.n + robot]
            last = self.leave[nodes[-1]]
            legs.append(0.0 if entered < 0 else float(self.matrix[last, entered]))
            return legs
        points = [self.starts[robot], *(self.tasks[t] for t in route)]
        legs = [math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(points, points[1:])]
        if self.open[robot]:
            legs.append(0.0)
        else:
            end = self.ends[robot]
            legs.append(math.hypot(end[0] - points[-1][0], end[1] - points[-1][1]))
        return legs


def _timed(problem: Problem) -> bool:
    rules = problem.constraints
    w = rules.time_windows
    return bool(
        w.shape[1] > 1
        or (w[:, 0, 0] != 0).any()
        or np.isfinite(w[:, 0, 1]).any()
        or (rules.shift[:, 0] != 0).any()
        or np.isfinite(rules.shift[:, 1]).any()
    )


def _first_open(windows: list[tuple[float, float]], arrival: float) -> float | None:
    """The earliest time >= arrival inside a window (None: every window has closed)."""
    for earliest, latest in windows:
        begin = max(arrival, earliest)
        if begin <= latest + TOLERANCE * max(1.0, abs(latest)):
            return begin
    return None


def measure(
    problem: Problem, solution: Solution, start_times: Sequence[float] | None = None
) -> Measured:
    """Lengths, durations, arrival times and unassigned tasks of well-formed routes (timed
    from ``start_times``, or the shifts' starts, when the problem has windows or shifts)."""
    if _timed(problem):
        return _measure_timed(problem, solution, start_times)
    rules = problem.constraints
    speed = [float(v) for v in rules.speed]
    service = [float(v) for v in rules.service_time]
    legs_of = _Legs(problem)
    lengths: list[float] = []
    durations: list[float] = []
    arrivals: list[tuple[float, ...]] = []
    served: set[int] = set()
    for robot, stops in enumerate(solution.routes):
        route = [int(t) for t in stops]
        served.update(route)
        legs = legs_of.route(robot, route)
        clock, reached = 0.0, []
        for leg, task in zip(legs, route):
            clock += leg / speed[robot]
            reached.append(clock)
            clock += service[task]
        length = math.fsum(legs)
        lengths.append(length)
        durations.append(length / speed[robot] + math.fsum(service[t] for t in route))
        arrivals.append(tuple(reached))
    unassigned = tuple(t for t in range(problem.num_tasks) if t not in served)
    return Measured(tuple(lengths), tuple(durations), tuple(arrivals), unassigned)


def _measure_timed(
    problem: Problem, solution: Solution, start_times: Sequence[float] | None
) -> Measured:
    rules = problem.constraints
    speed = [float(v) for v in rules.speed]
    service = [float(v) for v in rules.service_time]
    shift = [(float(a), float(b)) for a, b in rules.shift]
    windows = [
        [(float(a), float(b)) for a, b in row if math.isfinite(a)] for row in rules.time_windows
    ]
    legs_of = _Legs(problem)
    lengths, durations, arrivals, begins, starts, ends = [], [], [], [], [], []
    found: list[str] = []
    served: set[int] = set()
    for robot, stops in enumerate(solution.routes):
        route = [int(t) for t in stops]
        served.update(route)
        legs = legs_of.route(robot, route)
        leave = shift[robot][0]
        if start_times is not None:
            if float(start_times[robot]) < leave * (1.0 - TOLERANCE) - TOLERANCE:
                found.append(
                    f"robot {robot}: leaves at {float(start_times[robot]):.9g}, before its "
                    f"shift starts at {leave:.9g}"
                )
            leave = float(start_times[robot])
        clock, reached, served_at = leave, [], []
        for leg, task in zip(legs, route):
            clock += leg / speed[robot]
            reached.append(clock)
            begin = _first_open(windows[task], clock)
            if begin is None:
                found.append(
                    f"robot {robot}: reaches task {task} at {clock:.9g}, after its windows"
                )
                begin = clock
            served_at.append(begin)
            clock = begin + service[task]
        clock += legs[-1] / speed[robot]
        if not _within(clock, shift[robot][1]):
            found.append(
                f"robot {robot}: ends at {clock:.9g}, after its shift ends at {shift[robot][1]:.9g}"
            )
        lengths.append(math.fsum(legs))
        durations.append(clock - leave)
        arrivals.append(tuple(reached))
        begins.append(tuple(served_at))
        starts.append(leave)
        ends.append(clock)
    unassigned = tuple(t for t in range(problem.num_tasks) if t not in served)
    return Measured(
        tuple(lengths),
        tuple(durations),
        tuple(arrivals),
        unassigned,
        start_times=tuple(starts),
        end_times=tuple(ends),
        service_starts=tuple(begins),
        late=tuple(found),
    )


def _must_serve_all(problem: Problem) -> bool:
    """No limit and no skill: every plan can serve every task, so every answer must."""
    rules = problem.constraints
    limits = np.isfinite(rules.max_distance).any() or np.isfinite(rules.max_duration).any()
    return not (limits or rules.task_skills.any() or _timed(problem))


def _structure(problem: Problem, solution: Solution, require_all: bool) -> tuple[list[str], bool]:
    """(violations, well-formed): the route count, task indices and how often each is visited."""
    n, m = problem.num_tasks, problem.num_robots
    if len(solution.routes) != m:
        return [f"{len(solution.routes)} routes for {m} robots"], False
    found: list[str] = []
    visits: dict[int, list[int]] = {}
    well_formed = True
    for robot, route in enumerate(solution.routes):
        for task in route:
            if not (isinstance(task, (int, np.integer)) and 0 <= int(task) < n):
                found.append(f"robot {robot} visits unknown task {task!r}")
                well_formed = False
                continue
            visits.setdefault(int(task), []).append(robot)
    for task, robots in sorted(visits.items()):
        if len(robots) > 1:
            found.append(f"task {task} is visited {len(robots)} times (robots {robots})")
    if require_all:
        missing = [t for t in range(n) if t not in visits]
        if missing:
            found.append(f"{len(missing)} tasks are not visited: {missing[:10]}")
    return found, well_formed


def check(
    problem: Problem,
    solution: Solution,
    *,
    lengths: Sequence[float] | None = None,
    durations: Sequence[float] | None = None,
    arrival_times: Sequence[Sequence[float]] | None = None,
    require_all: bool | None = None,
    start_times: Sequence[float] | None = None,
    end_times: Sequence[float] | None = None,
    service_starts: Sequence[Sequence[float]] | None = None,
) -> Verdict:
    """Every rule ``solution`` breaks on ``problem``, from recomputed numbers.

    ``lengths``, ``durations``, ``arrival_times``: what the method claimed (checked when
    given). ``require_all``: every task must be visited (default: when the problem has no
    limit and no skill, where nothing can force a task out). ``start_times``, ``end_times``,
    ``service_starts``: a timed plan's claimed schedule (the routes are timed from the
    claimed start times; each claim is checked against the recomputed one).
    """
    must_serve = _must_serve_all(problem) if require_all is None else require_all
    found, well_formed = _structure(problem, solution, must_serve)
    if not well_formed:
        return Verdict(tuple(found), None)
    measured = measure(problem, solution, start_times)
    found += list(measured.late)
    rules = problem.constraints
    robot_skills = rules.robot_skills.tolist()
    task_skills = rules.task_skills.tolist()
    for robot, route in enumerate(solution.routes):
        lacking = [
            int(task)
            for task in route
            if any(need and not have for need, have in zip(task_skills[task], robot_skills[robot]))
        ]
        if lacking:
            found.append(f"robot {robot} lacks skills for tasks {lacking[:10]}")
        limit = float(rules.max_distance[robot])
        if not _within(measured.lengths[robot], limit):
            found.append(
                f"robot {robot} travels {measured.lengths[robot]:.9g} > max_distance {limit:.9g}"
            )
        limit = float(rules.max_duration[robot])
        if not _within(measured.durations[robot], limit):
            found.append(
                f"robot {robot} needs {measured.durations[robot]:.9g} > max_duration {limit:.9g}"
            )
    found += _claims(measured, lengths, durations, arrival_times)
    if end_times is not None and measured.end_times:
        for robot, (c, a) in enumerate(zip(end_times, measured.end_times)):
            if not _close(c, a):
                found.append(f"robot {robot}: claimed end {float(c):.9g}, recomputed {a:.9g}")
    if service_starts is not None and measured.service_starts:
        for robot, (claimed, actual) in enumerate(zip(service_starts, measured.service_starts)):
            wrong = [k for k, (c, a) in enumerate(zip(claimed, actual)) if not _close(c, a)]
            if len(claimed) != len(actual) or wrong:
                found.append(f"robot {robot}: claimed service starts differ from {actual[:5]}")
    return Verdict(tuple(found), measured)


def _claims(
    measured: Measured,
    lengths: Sequence[float] | None,
    durations: Sequence[float] | None,
    arrival_times: Sequence[Sequence[float]] | None,
) -> list[str]:
    found = []
    for name, claimed, actual in (
        ("length", lengths, measured.lengths),
        ("duration", durations, measured.durations),
    ):
        if claimed is None:
            continue
        if len(claimed) != len(actual):
            found.append(f"{len(claimed)} claimed {name}s for {len(actual)} routes")
            continue
        for robot, (c, a) in enumerate(zip(claimed, actual)):
            if not _close(c, a):
                found.append(f"robot {robot}: claimed {name} {float(c):.9g}, recomputed {a:.9g}")
    if arrival_times is not None:
        if len(arrival_times) != len(measured.arrivals):
            found.append(
                f"arrival times for {len(arrival_times)} routes, {len(measured.arrivals)} routes"
            )
            return found
        for robot, (claimed_times, actual_times) in enumerate(
            zip(arrival_times, measured.arrivals)
        ):
            if len(claimed_times) != len(actual_times):
                found.append(
                    f"robot {robot}: {len(claimed_times)} arrival times for "
                    f"{len(actual_times)} tasks"
                )
                continue
            wrong = [
                k for k, (c, a) in enumerate(zip(claimed_times, actual_times)) if not _close(c, a)
            ]
            if wrong:
                k = wrong[0]
                found.append(
                    f"robot {robot}: claimed arrival {float(claimed_times[k]):.9g} at stop {k}, "
                    f"recomputed {actual_times[k]:.9g} ({len(wrong)} stops wrong)"
                )
    return found


# -- Shipments: loads, pairing and precedence, from the raw request body ----------------------
#
# Nothing below reads ``core.Problem`` or ``core.Constraints``: the loads are recomputed from
# the request's own ``robots[].capacity``, ``tasks[].delivery`` / ``pickup`` and
# ``shipments[].amount``, and the node layout the API promises (plain tasks ``0..T-1``, then
# shipment ``s`` as pickup node ``T + 2s`` and delivery node ``T + 2s + 1``) is re-implemented
# here, so a mapping that numbered the nodes otherwise would show up as broken pairs.


@dataclass(frozen=True)
class ShipmentVerdict:
    """``violations``: one line per broken rule (empty: the plan passes); ``loads``: per
    route the recomputed load at its start and after each stop (one list per dimension)."""

    violations: tuple[str, ...]
    loads: tuple[tuple[tuple[float, ...], ...], ...]

    @property
    def passed(self) -> bool:
        return not self.violations


def _amounts(values: Sequence[float] | None, dims: int) -> list[float]:
    """A per-dimension amount of the body (absent: zero in every dimension)."""
    return [0.0] * dims if values is None else [float(v) for v in values]


def _dimensions(request: dict[str, Any]) -> int:
    """The number of load dimensions: from the capacities, else from any amount."""
    for robot in request["robots"]:
        if robot.get("capacity") is not None:
            return len(robot["capacity"])
    for item in [*request.get("shipments", []), *request.get("tasks", [])]:
        for key in ("amount", "delivery", "pickup"):
            value = item.get(key)
            if isinstance(value, list):
                return len(value)
    return 0


def request_steps(
    request: dict[str, Any], routes: Sequence[Sequence[int]]
) -> list[list[dict[str, str]]]:
    """Node routes of the problem the request maps to, as answer steps ``{type, id}`` (the
    API's node layout, re-implemented: tasks first, then each shipment's pickup and drop)."""
    tasks = request.get("tasks", [])
    shipments = request.get("shipments", [])
    count = len(tasks)
    steps = []
    for route in routes:
        row = []
        for node in (int(v) for v in route):
            if node < count:
                row.append({"type": "task", "id": str(tasks[node]["id"])})
            else:
                s, second = divmod(node - count, 2)
                kind = "delivery" if second else "pickup"
                row.append({"type": kind, "id": str(shipments[s]["id"])})
        steps.append(row)
    return steps


def check_shipments(
    request: dict[str, Any],
    steps: Sequence[Sequence[dict[str, Any]]],
    *,
    require_all: bool = True,
) -> ShipmentVerdict:
    """Every pickup-and-delivery rule the answer ``steps`` (one list per robot, in request
    order, each step ``{type: task | pickup | delivery, id, load?}``) breaks on ``request``:
    unknown ids, a stop served twice, half shipments (one stop without the other on the same
    route), a drop before its pickup, a load outside ``[0, capacity]`` at the start or after
    any stop, and a claimed ``load`` that differs from the recomputed one; with
    ``require_all``, every task and shipment unserved. A shipment in a robot's ``carrying``
    was picked up before the plan: its pickup counts as done at that robot's start (its
    amount on board there), so only its delivery may be a step."""
    robots = request["robots"]
    tasks = {str(t["id"]): t for t in request.get("tasks", [])}
    shipments = {str(s["id"]): s for s in request.get("shipments", [])}
    dims = _dimensions(request)
    found: list[str] = []
    if len(steps) != len(robots):
        return ShipmentVerdict((f"{len(steps)} routes for {len(robots)} robots",), ())
    seen: dict[tuple[str, str], int] = {}  # (type, id) -> robot
    position: dict[tuple[str, str], int] = {}
    carried: list[list[str]] = []
    for robot, spec in enumerate(robots):
        mine = [str(ident) for ident in spec.get("carrying", [])]
        carried.append(mine)
        for ident in mine:
            if ident not in shipments:
                found.append(f"robot {robot}: carries unknown shipment {ident!r}")
            elif ("pickup", ident) in seen:
                found.append(
                    f"shipment {ident!r} carried twice "
                    f"(robots {seen[('pickup', ident)]} and {robot})"
                )
            else:
                seen[("pickup", ident)] = robot
                position[("pickup", ident)] = -1  # before the route's first stop
    all_loads = []
    for robot, route in enumerate(steps):
        capacity = robots[robot].get("capacity")
        limit = [math.inf] * dims if capacity is None else [float(v) for v in capacity]
        if len(limit) != dims:
            found.append(f"robot {robot}: {len(limit)} capacity dimensions, expected {dims}")
            limit = [math.inf] * dims
        known = []
        for k, step in enumerate(route):
            kind, ident = str(step.get("type")), str(step.get("id"))
            key = (kind, ident)
            if (kind == "task" and ident not in tasks) or (
                kind in ("pickup", "delivery") and ident not in shipments
            ):
                found.append(f"robot {robot} stop {k}: unknown {kind} {ident!r}")
                continue
            if kind not in ("task", "pickup", "delivery"):
                found.append(f"robot {robot} stop {k}: unknown step type {kind!r}")
                continue
            if key in seen:
                found.append(f"{kind} {ident!r} served twice (robots {seen[key]} and {robot})")
                continue
            seen[key] = robot
            position[key] = k
            known.append((k, step, kind, ident))
        # the load: the plain tasks' deliveries on board at the start, then stop by stop
        load = [0.0] * dims
        for ident in carried[robot]:
            if ident in shipments:
                for d, v in enumerate(_amounts(shipments[ident].get("amount"), dims)):
                    load[d] += v
        for _, _, kind, ident in known:
            if kind == "task":
                for d, v in enumerate(_amounts(tasks[ident].get("delivery"), dims)):
                    load[d] += v
        loads = [tuple(load)]
        where = ["at its start"]
        for k, step, kind, ident in known:
            if kind == "task":
                task = tasks[ident]
                change = [
                    p - q
                    for p, q in zip(
                        _amounts(task.get("pickup"), dims), _amounts(task.get("delivery"), dims)
                    )
                ]
            else:
                amount = _amounts(shipments[ident].get("amount"), dims)
                change = amount if kind == "pickup" else [-v for v in amount]
            load = [a + b for a, b in zip(load, change)]
            loads.append(tuple(load))
            where.append(f"after stop {k} ({kind} {ident!r})")
            claimed = step.get("load")
            if claimed is not None and (
                len(claimed) != dims or any(not _close(c, a) for c, a in zip(claimed, load))
            ):
                found.append(
                    f"robot {robot} stop {k}: claimed load {list(claimed)}, recomputed {load}"
                )
        for point, values in zip(where, loads):
            for d, (value, cap) in enumerate(zip(values, limit)):
                if value < -TOLERANCE:
                    found.append(f"robot {robot} {point}: load {value:g} < 0 in dimension {d}")
                elif not _within(value, cap):
                    found.append(
                        f"robot {robot} {point}: load {value:g} > capacity {cap:g} in dimension {d}"
                    )
        all_loads.append(tuple(loads))
    for ident in shipments:
        at_pickup, at_drop = seen.get(("pickup", ident)), seen.get(("delivery", ident))
        if at_pickup is None and at_drop is None:
            if require_all:
                found.append(f"shipment {ident!r} is not served")
        elif at_pickup is None or at_drop is None:
            served = "pickup" if at_drop is None else "delivery"
            found.append(f"half shipment {ident!r}: only its {served} is served")
        elif at_pickup != at_drop:
            found.append(
                f"shipment {ident!r}: pickup on robot {at_pickup}, delivery on robot {at_drop}"
            )
        elif position[("pickup", ident)] > position[("delivery", ident)]:
            found.append(
                f"shipment {ident!r}: delivered before it is picked up (robot {at_pickup})"
            )
    if require_all:
        missing = [ident for ident in tasks if ("task", ident) not in seen]
        if missing:
            found.append(f"{len(missing)} tasks are not served: {missing[:10]}")
    return ShipmentVerdict(tuple(found), tuple(all_loads))
