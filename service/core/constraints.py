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
  task can be served, lower priorities are left out first.

With every value at its default the problem is the paper's: durations equal tour lengths
exactly (``length / 1.0 + 0.0``), so nothing changes for a request that does not use them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .errors import InvalidProblemError

MAX_PRIORITY = 100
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


@dataclass(frozen=True, eq=False)
class Constraints:
    speed: np.ndarray
    max_distance: np.ndarray
    max_duration: np.ndarray
    robot_skills: np.ndarray
    service_time: np.ndarray
    task_skills: np.ndarray
    priority: np.ndarray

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
        )

    @cached_property
    def constrained(self) -> bool:
        """Some task may be left out: limits or skills."""
        return self.has_limits or self.has_skills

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
        )
