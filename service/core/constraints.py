"""What real fleets add to the textbook problem: speeds, limits, service times, skills, priority.

``Constraints`` holds one value per robot and per task, validated once:

* ``speed[j]`` (> 0): distance units per time unit; a route's *duration* is its travel cost
  divided by the robot's speed plus the service times of its tasks (the paper's "travel plus
  stay time"), and the objective (eq. 10) is on durations;
* ``max_distance[j]`` (paper eq. 9, the endurance mileage) and ``max_duration[j]`` (> 0, ``inf``
  for none): hard limits on the route, start to end;
* ``robot_skills`` ``(m, S)`` and ``task_skills`` ``(n, S)`` (bool): a task may only go to a
  robot that has all of its skills (``allowed``);
* ``service_time[i]`` (>= 0, time units) and ``priority[i]`` (integer 0-100): when not every
  task can be served, lower priorities are left out first;
* ``time_windows`` ``(n, K, 2)``: task ``i``'s service must start inside one of its windows
  (sorted, disjoint, ``0 <= earliest <= latest``; padded with ``[inf, inf]``; a task without
  windows has the one window ``[0, inf]``), and ``shift`` ``(m, 2)``: robot ``j`` leaves its
  start not before ``shift[j, 0]`` and reaches its end by ``shift[j, 1]`` (``[0, inf]``).
  Times count from the plan's time 0 ("now"); a robot that arrives early waits;
* ``previous_robot[i]`` (-1: none) and ``reassignment_cost`` (>= 0, time units): the robot
  task ``i`` had in the plan the fleet is executing, and what the objective adds for every
  task that ends on another robot (a re-plan should not shuffle the fleet for nothing);
* loads over ``D`` dimensions (``D = 0``: nothing is carried): ``capacity`` ``(m, D)`` (>= 0,
  ``inf``: unlimited in that dimension), and per task ``delivery`` / ``pickup`` ``(n, D)``
  (VROOM's job semantics: a plain task's delivery is on board from the robot's start and is
  dropped at the task, its pickup is loaded at the task and stays on board to the end) and
  ``amount`` ``(n, D)`` (a shipment's amount, on both of its nodes);
* shipments as ``pair`` ``(n,)``: ``-1`` for a plain task, else the index of the shipment's
  other node. Of the two nodes of a pair the LOWER index is the pickup, the higher the delivery
  (``role``); both must go to the same robot, the pickup first, the amount on board between.

The load along a route: ``load_0`` = the delivery of its plain tasks; at each stop ``load +=
pickup - delivery`` (plain task), ``+= amount`` (pickup node), ``-= amount`` (delivery node); the
route is feasible iff ``0 <= load <= capacity`` at every point, start included, and ``load_0 +
start_reserve <= capacity``: ``start_reserve`` ``(m, D)`` (>= 0, default 0) is room a robot's
start load must leave free, because the robot drove a stretch before this problem's start
with that load on board and more (``core.commitments``: the peak of a committed chain above
what it leaves on board).

With every value at its default the problem is the paper's: durations equal tour lengths
exactly (``length / 1.0 + 0.0``), so nothing changes for a request that does not use them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .errors import InvalidProblemError

MAX_PRIORITY = 100
#: Windows per task at most (the forward pass is O(K) per stop).
MAX_WINDOWS = 32
#: Limits are checked with this relative slack: lengths summed in another order differ in the
#: last bits, and a plan must not be refused for that.
LIMIT_TOLERANCE = 1e-9


def within(value: np.ndarray | float, limit: np.ndarray | float) -> np.ndarray:
    """``value <= limit`` up to ``LIMIT_TOLERANCE`` (relative); an infinite limit always holds."""
    return np.asarray(value <= limit * (1.0 + LIMIT_TOLERANCE) + LIMIT_TOLERANCE)


def _vector(name: str, values: object, size: int, default: float) -> np.ndarray:
    if values is None:
        array = np.full(size, default, dtype=np.float64)
    else:
        try:
            array = np.array(values, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidProblemError(f"{name} must be numeric", field=f"/{name}") from exc
        if array.shape != (size,):
            raise InvalidProblemError(
                f"{name} must have {size} entries, got shape {array.shape}", field=f"/{name}"
            )
    array.setflags(write=False)
    return array


def _first_bad(name: str, bad: np.ndarray, rule: str) -> None:
    if bad.any():
        index = int(np.flatnonzero(bad)[0])
        raise InvalidProblemError(f"{name}[{index}] must be {rule}", field=f"/{name}/{index}")


def _windows(values: object, n: int) -> np.ndarray:
    """``(n, K, 2)`` windows from one list of ``[earliest, latest]`` pairs (or None) per task."""
    if values is None:
        array = np.zeros((n, 1, 2), dtype=np.float64)
        array[:, :, 1] = np.inf
        array.setflags(write=False)
        return array
    rows = list(values)  # type: ignore[call-overload]
    if len(rows) != n:
        raise InvalidProblemError(f"time_windows must have {n} entries", field="/time_windows")
    width = max([1] + [len(row) for row in rows if row is not None])
    array = np.full((n, width, 2), np.inf, dtype=np.float64)
    for task, row in enumerate(rows):
        if row is None or len(row) == 0:
            array[task, 0] = (0.0, np.inf)
            continue
        if len(row) > MAX_WINDOWS:
            raise InvalidProblemError(
                f"time_windows[{task}] has {len(row)} windows, at most {MAX_WINDOWS}",
                field=f"/time_windows/{task}",
            )
        try:
            pairs = np.array(row, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidProblemError(
                f"time_windows[{task}] must be [earliest, latest] pairs",
                field=f"/time_windows/{task}",
            ) from exc
        if pairs.ndim != 2 or pairs.shape[1] != 2:
            raise InvalidProblemError(
                f"time_windows[{task}] must be [earliest, latest] pairs",
                field=f"/time_windows/{task}",
            )
        previous_end = -np.inf
        for k, (earliest, latest) in enumerate(pairs.tolist()):
            pointer = f"/time_windows/{task}/{k}"
            if not (np.isfinite(earliest) and np.isfinite(latest)):
                raise InvalidProblemError(
                    f"time window {k} of task {task} is not finite", field=pointer
                )
            if earliest < 0:
                raise InvalidProblemError(
                    f"time window {k} of task {task} starts before 0", field=pointer
                )
            if latest < earliest:
                raise InvalidProblemError(
                    f"time window {k} of task {task} ends ({latest:g}) before it starts "
                    f"({earliest:g})",
                    field=pointer,
                )
            if earliest <= previous_end:
                raise InvalidProblemError(
                    f"time window {k} of task {task} is not after window {k - 1} (windows must "
                    "be sorted and must not overlap)",
                    field=pointer,
                )
            previous_end = latest
        array[task, : len(pairs)] = pairs
    array.setflags(write=False)
    return array


def _shift(values: object, m: int) -> np.ndarray:
    if values is None:
        array = np.zeros((m, 2), dtype=np.float64)
        array[:, 1] = np.inf
    else:
        try:
            array = np.array(values, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidProblemError(
                "shift must be [earliest_start, latest_end] pairs", field="/shift"
            ) from exc
        if array.shape != (m, 2):
            raise InvalidProblemError(
                f"shift must have shape ({m}, 2), got {array.shape}", field="/shift"
            )
        for robot, (earliest, latest) in enumerate(array.tolist()):
            pointer = f"/shift/{robot}"
            if not np.isfinite(earliest) or earliest < 0 or np.isnan(latest):
                raise InvalidProblemError(
                    f"shift[{robot}] must start at a finite time >= 0", field=pointer
                )
            if latest < earliest:
                raise InvalidProblemError(
                    f"shift[{robot}] ends ({latest:g}) before it starts ({earliest:g})",
                    field=pointer,
                )
    array.setflags(write=False)
    return array


def _skills(name: str, values: object, rows: int, columns: int | None) -> np.ndarray:
    if values is None:
        array = np.zeros((rows, columns or 0), dtype=bool)
    else:
        array = np.array(values, dtype=bool)
        if array.size == 0:
            array = array.reshape(rows, columns or 0)
        if array.ndim != 2 or array.shape[0] != rows:
            raise InvalidProblemError(
                f"{name} must have shape ({rows}, skills), got {array.shape}", field=f"/{name}"
            )
    array.setflags(write=False)
    return array


def _load_rows(name: str, values: object, rows: int) -> np.ndarray | None:
    """``(rows, D)`` float64 from one list of per-dimension amounts per row (None: not given);
    a row of another length than the first is refused at its own pointer."""
    if values is None:
        return None
    try:
        array = np.array(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        _ragged_row(name, values, exc)
        raise InvalidProblemError(f"{name} must be numeric", field=f"/{name}") from exc
    if array.size == 0 and array.shape[0] == rows:
        array = array.reshape(rows, 0 if array.ndim < 2 else array.shape[1])
    if array.ndim != 2 or array.shape[0] != rows:
        raise InvalidProblemError(
            f"{name} must have {rows} rows of one amount per load dimension, got shape "
            f"{array.shape}",
            field=f"/{name}",
        )
    return array


def _ragged_row(name: str, values: object, exc: Exception) -> None:
    """Raise at the first row whose length differs from the first row's, if there is one."""
    try:
        lengths = [len(row) for row in values]  # type: ignore[attr-defined]
    except TypeError:
        return
    for index, length in enumerate(lengths):
        if length != lengths[0]:
            raise InvalidProblemError(
                f"{name}[{index}] has {length} load dimensions, {name}[0] has {lengths[0]}",
                field=f"/{name}/{index}",
            ) from exc


def _first_bad_cell(name: str, bad: np.ndarray, rule: str) -> None:
    if bad.any():
        row, column = (int(k) for k in np.argwhere(bad)[0])
        raise InvalidProblemError(
            f"{name}[{row}][{column}] must be {rule}", field=f"/{name}/{row}/{column}"
        )


def _loads(
    m: int, n: int, capacity: object, delivery: object, pickup: object, amount: object
) -> dict[str, np.ndarray]:
    """Capacity ``(m, D)`` and the per-task amounts ``(n, D)``, with one ``D`` for all: the
    capacity's when given (absent: unlimited in every dimension the amounts name)."""
    given = {
        "capacity": _load_rows("capacity", capacity, m),
        "delivery": _load_rows("delivery", delivery, n),
        "pickup": _load_rows("pickup", pickup, n),
        "amount": _load_rows("amount", amount, n),
    }
    named = [(name, array) for name, array in given.items() if array is not None]
    dims = named[0][1].shape[1] if named else 0
    first = named[0][0] if named else "capacity"
    result: dict[str, np.ndarray] = {}
    for name, array in given.items():
        if array is None:
            array = np.full((m, dims), np.inf) if name == "capacity" else np.zeros((n, dims))
        elif array.shape[1] != dims:
            raise InvalidProblemError(
                f"{name} has {array.shape[1]} load dimensions, {first} has {dims}",
                field=f"/{name}",
            )
        if name == "capacity":
            _first_bad_cell(name, np.isnan(array) | (array < 0), ">= 0 (inf for unlimited)")
        else:
            _first_bad_cell(name, ~(np.isfinite(array) & (array >= 0)), "finite and >= 0")
        array.setflags(write=False)
        result[name] = array
    return result


def _reserve(values: object, m: int, loads: dict[str, np.ndarray]) -> np.ndarray:
    """``start_reserve`` ``(m, D)``: finite and >= 0 (absent: zeros)."""
    dims = loads["capacity"].shape[1]
    if values is None:
        array = np.zeros((m, dims), dtype=np.float64)
    else:
        try:
            array = np.array(values, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidProblemError(
                "start_reserve must be numeric", field="/start_reserve"
            ) from exc
        if array.shape != (m, dims):
            raise InvalidProblemError(
                f"start_reserve must have shape ({m}, {dims}), got {array.shape}",
                field="/start_reserve",
            )
        _first_bad_cell("start_reserve", ~(np.isfinite(array) & (array >= 0)), "finite and >= 0")
    array.setflags(write=False)
    return array


def _pairs(values: object, n: int) -> np.ndarray:
    """``pair[i]``: -1 or the other node of task ``i``'s shipment, checked to be symmetric."""
    if values is None:
        array = np.full(n, -1, dtype=np.int64)
    else:
        array = np.array(values)
        if array.shape != (n,) or (n and not np.issubdtype(array.dtype, np.integer)):
            raise InvalidProblemError(f"pair must be {n} integers", field="/pair")
        array = array.astype(np.int64)
        nodes = np.arange(n)
        _first_bad("pair", (array < -1) | (array >= n) | (array == nodes), "-1 or another task")
        paired = array >= 0
        _first_bad(
            "pair",
            paired & (array[np.where(paired, array, 0)] != nodes),
            "symmetric (pair[pair[i]] == i)",
        )
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Constraints:
    speed: np.ndarray
    max_distance: np.ndarray
    max_duration: np.ndarray
    robot_skills: np.ndarray
    service_time: np.ndarray
    task_skills: np.ndarray
    priority: np.ndarray
    time_windows: np.ndarray
    shift: np.ndarray
    previous_robot: np.ndarray
    reassignment_cost: float
    capacity: np.ndarray
    delivery: np.ndarray
    pickup: np.ndarray
    amount: np.ndarray
    pair: np.ndarray
    start_reserve: np.ndarray

    def __init__(
        self,
        num_robots: int,
        num_tasks: int,
        *,
        speed: object = None,
        max_distance: object = None,
        max_duration: object = None,
        robot_skills: object = None,
        service_time: object = None,
        task_skills: object = None,
        priority: object = None,
        time_windows: object = None,
        shift: object = None,
        previous_robot: object = None,
        reassignment_cost: float = 0.0,
        capacity: object = None,
        delivery: object = None,
        pickup: object = None,
        amount: object = None,
        pair: object = None,
        start_reserve: object = None,
    ) -> None:
        m, n = int(num_robots), int(num_tasks)
        speed_a = _vector("speed", speed, m, 1.0)
        _first_bad("speed", ~(np.isfinite(speed_a) & (speed_a > 0)), "a finite number > 0")
        limits = {}
        for name, values in (("max_distance", max_distance), ("max_duration", max_duration)):
            array = _vector(name, values, m, np.inf)
            _first_bad(name, np.isnan(array) | (array <= 0), "> 0 (inf for no limit)")
            limits[name] = array
        service = _vector("service_time", service_time, n, 0.0)
        _first_bad("service_time", ~(np.isfinite(service) & (service >= 0)), "finite and >= 0")
        if priority is None:
            priority_a = np.zeros(n, dtype=np.int64)
        else:
            priority_a = np.array(priority)
            if priority_a.shape != (n,) or (n and not np.issubdtype(priority_a.dtype, np.integer)):
                raise InvalidProblemError(f"priority must be {n} integers", field="/priority")
            priority_a = priority_a.astype(np.int64)
        _first_bad("priority", (priority_a < 0) | (priority_a > MAX_PRIORITY), "in 0..100")
        priority_a.setflags(write=False)
        robot_s = _skills("robot_skills", robot_skills, m, None)
        task_s = _skills("task_skills", task_skills, n, robot_s.shape[1])
        if robot_skills is None and task_s.shape[1]:
            robot_s = np.zeros((m, task_s.shape[1]), dtype=bool)
            robot_s.setflags(write=False)
        if task_s.shape[1] != robot_s.shape[1]:
            raise InvalidProblemError(
                f"task_skills has {task_s.shape[1]} skill columns, robot_skills {robot_s.shape[1]}"
            )
        object.__setattr__(self, "speed", speed_a)
        object.__setattr__(self, "max_distance", limits["max_distance"])
        object.__setattr__(self, "max_duration", limits["max_duration"])
        object.__setattr__(self, "robot_skills", robot_s)
        object.__setattr__(self, "service_time", service)
        object.__setattr__(self, "task_skills", task_s)
        object.__setattr__(self, "priority", priority_a)
        object.__setattr__(self, "time_windows", _windows(time_windows, n))
        object.__setattr__(self, "shift", _shift(shift, m))
        if previous_robot is None:
            previous = np.full(n, -1, dtype=np.int64)
        else:
            previous = np.array(previous_robot)
            if previous.shape != (n,) or (n and not np.issubdtype(previous.dtype, np.integer)):
                raise InvalidProblemError(
                    f"previous_robot must be {n} integers", field="/previous_robot"
                )
            previous = previous.astype(np.int64)
        _first_bad("previous_robot", (previous < -1) | (previous >= m), f"in -1..{m - 1}")
        previous.setflags(write=False)
        cost = float(reassignment_cost)
        if not (np.isfinite(cost) and cost >= 0):
            raise InvalidProblemError(
                "reassignment_cost must be finite and >= 0", field="/reassignment_cost"
            )
        object.__setattr__(self, "previous_robot", previous)
        object.__setattr__(self, "reassignment_cost", cost)
        loads = _loads(m, n, capacity, delivery, pickup, amount)
        pair_a = _pairs(pair, n)
        self._check_shipments(pair_a, loads, task_s, priority_a)
        for name, array in loads.items():
            object.__setattr__(self, name, array)
        object.__setattr__(self, "pair", pair_a)
        object.__setattr__(self, "start_reserve", _reserve(start_reserve, m, loads))

    @staticmethod
    def _check_shipments(
        pair: np.ndarray, loads: dict[str, np.ndarray], skills: np.ndarray, priority: np.ndarray
    ) -> None:
        """A plain task carries no shipment amount, a shipment node no task delivery/pickup;
        the two nodes of a shipment carry one amount and share skills and priority."""
        paired = pair >= 0
        other = np.where(paired, pair, np.arange(len(pair)))
        amount = loads["amount"]
        _first_bad("amount", ~paired & (amount != 0).any(axis=1), "zero on a plain task")
        for name in ("delivery", "pickup"):
            _first_bad(name, paired & (loads[name] != 0).any(axis=1), "zero on a shipment node")
        _first_bad(
            "amount", paired & (amount != amount[other]).any(axis=1), "equal on both shipment nodes"
        )
        _first_bad(
            "task_skills",
            paired & (skills != skills[other]).any(axis=1),
            "equal on both shipment nodes",
        )
        _first_bad(
            "priority", paired & (priority != priority[other]), "equal on both shipment nodes"
        )

    @property
    def num_robots(self) -> int:
        return len(self.speed)

    @property
    def num_tasks(self) -> int:
        return len(self.service_time)

    @cached_property
    def allowed(self) -> np.ndarray:
        """``allowed[i, j]``: robot ``j`` has every skill task ``i`` needs."""
        if self.task_skills.shape[1] == 0:
            result = np.ones((self.num_tasks, self.num_robots), dtype=bool)
        else:
            # a task is allowed unless it needs a skill the robot lacks
            missing = self.task_skills.astype(np.int64) @ (~self.robot_skills).T.astype(np.int64)
            result = missing == 0
        result.setflags(write=False)
        return result

    @cached_property
    def has_skills(self) -> bool:
        return bool(self.task_skills.any())

    @cached_property
    def has_limits(self) -> bool:
        return bool(np.isfinite(self.max_distance).any() or np.isfinite(self.max_duration).any())

    @cached_property
    def has_priorities(self) -> bool:
        return bool(self.num_tasks and self.priority.min() != self.priority.max())

    @cached_property
    def has_windows(self) -> bool:
        """Some task has a window other than ``[0, inf]``."""
        w = self.time_windows
        return bool(w.shape[1] > 1 or (w[:, 0, 0] != 0).any() or np.isfinite(w[:, 0, 1]).any())

    @cached_property
    def has_shifts(self) -> bool:
        """Some robot starts after 0 or must end by a finite time."""
        return bool((self.shift[:, 0] != 0).any() or np.isfinite(self.shift[:, 1]).any())

    @cached_property
    def timed(self) -> bool:
        """Routes are timed: windows or shifts (then a route's value is its end time)."""
        return self.has_windows or self.has_shifts

    @cached_property
    def multi_window(self) -> bool:
        """Some task has more than one window (exact forward evaluation, not O(1) segments)."""
        return bool(np.isfinite(self.time_windows[:, 1:, 0]).any())

    @cached_property
    def has_reassignment(self) -> bool:
        """Moving a task off its previous robot costs something."""
        return bool(self.reassignment_cost > 0 and (self.previous_robot >= 0).any())

    def reassigned(self, assignment: np.ndarray) -> int:
        """Tasks with a previous robot that ``assignment`` (robot per task, -1: none) gives
        to another robot (left-out tasks are not counted)."""
        previous = self.previous_robot
        moved = (previous >= 0) & (assignment >= 0) & (assignment != previous)
        return int(moved.sum())

    @property
    def num_dimensions(self) -> int:
        """Load dimensions ``D`` (0: nothing is carried)."""
        return int(self.capacity.shape[1])

    @cached_property
    def role(self) -> np.ndarray:
        """Per task: 0 a plain task, 1 a shipment's pickup, 2 its delivery (the pair's lower
        index is the pickup)."""
        nodes = np.arange(self.num_tasks)
        result = np.where(self.pair < 0, 0, np.where(self.pair > nodes, 1, 2)).astype(np.int8)
        result.setflags(write=False)
        return result

    @cached_property
    def has_loads(self) -> bool:
        """Capacity can bind: some dimension has a finite capacity and a non-zero amount."""
        if self.num_dimensions == 0:
            return False
        limited = np.isfinite(self.capacity).any(axis=0)
        carried = (self.delivery != 0) | (self.pickup != 0) | (self.amount != 0)
        return bool((limited & carried.any(axis=0)).any())

    @cached_property
    def has_pairs(self) -> bool:
        """Some tasks are shipments (a pickup and a delivery for the same robot, in order)."""
        return bool((self.pair >= 0).any())

    @cached_property
    def loaded(self) -> bool:
        """What a route carries limits it: capacities that can bind, or shipments' order."""
        return self.has_loads or self.has_pairs

    @cached_property
    def inverse_speed(self) -> np.ndarray:
        result = 1.0 / self.speed
        result.setflags(write=False)
        return result

    @cached_property
    def trivial(self) -> bool:
        """The paper's problem: unit speeds, no service time, no limit, no skill."""
        return bool(
            (self.speed == 1.0).all()
            and not self.service_time.any()
            and not self.has_limits
            and not self.has_skills
            and not self.timed
            and not self.loaded
        )

    @cached_property
    def constrained(self) -> bool:
        """Some task may be left out, or a route's content is limited: limits, skills, windows,
        shifts, capacities or shipments."""
        return self.has_limits or self.has_skills or self.timed or self.loaded

    def scaled(self, factor: float) -> Constraints:
        """The same fleet on a map scaled by ``factor`` (distances scale, durations with them)."""
        return Constraints(
            self.num_robots,
            self.num_tasks,
            speed=self.speed,
            max_distance=self.max_distance * factor,
            max_duration=self.max_duration * factor,
            robot_skills=self.robot_skills,
            service_time=self.service_time * factor,
            task_skills=self.task_skills,
            priority=self.priority,
            time_windows=self._scaled_windows(factor),
            shift=self.shift * factor if self.has_shifts else None,
            previous_robot=self.previous_robot,
            reassignment_cost=self.reassignment_cost * factor,
            **self._load_values(),
        )

    def _load_values(self) -> dict[str, np.ndarray]:
        """The load fields as constructor arguments (amounts are not scaled with the map)."""
        return {
            "capacity": self.capacity,
            "delivery": self.delivery,
            "pickup": self.pickup,
            "amount": self.amount,
            "pair": self.pair,
            "start_reserve": self.start_reserve,
        }

    def _scaled_windows(self, factor: float) -> list[list[list[float]]] | None:
        if not self.has_windows:
            return None
        rows: list[list[list[float]]] = []
        for row in self.time_windows:
            kept = row[np.isfinite(row[:, 0])]
            if len(kept) == 1 and kept[0, 0] == 0 and not np.isfinite(kept[0, 1]):
                rows.append([])  # always open
            else:
                rows.append((kept * factor).tolist())
        return rows

    def window_lists(self) -> list[list[list[float]]]:
        """Each task's windows as ``[earliest, latest]`` lists (``[]``: always open), the
        form ``time_windows`` takes."""
        return self._scaled_windows(1.0) or [[] for _ in range(self.num_tasks)]

    def replaced(self, **changes: object) -> Constraints:
        """A copy with some per-robot or per-task values replaced (same sizes)."""
        values: dict[str, object] = {
            "speed": self.speed,
            "max_distance": self.max_distance,
            "max_duration": self.max_duration,
            "robot_skills": self.robot_skills,
            "service_time": self.service_time,
            "task_skills": self.task_skills,
            "priority": self.priority,
            "time_windows": self._scaled_windows(1.0),
            "shift": self.shift,
            "previous_robot": self.previous_robot,
            "reassignment_cost": self.reassignment_cost,
            **self._load_values(),
        }
        values.update(changes)
        return Constraints(self.num_robots, self.num_tasks, **values)  # type: ignore[arg-type]
