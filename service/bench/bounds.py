"""Certified lower bounds on the makespan (the longest tour), per instance, for the benchmark.

Two bounds, the larger one is reported:

- **Farthest round trip.** Every task is served by some robot, whose route runs from its
  start through the task to its end (an open tour: to the task at least), so by the triangle
  inequality its length is at least ``d(start_j, t) + d(t, end_j)``. The makespan is thus at
  least ``max_t min_j`` of that round trip, and at least every robot's own start -> end leg
  (an empty route still pays it). Valid for any fleet given as coordinates.
- **Lagrangian (Held-Karp) bound on the sum of the tours,** single depot only (every robot
  starts and ends at one depot, closed tours). A solution with ``k`` non-empty tours is, over
  the tasks, a spanning forest with ``k`` components (each tour less its depot edges is a
  path) plus ``2k`` uses of depot edges (a one-task tour uses its edge twice), with every task
  of degree 2. Dropping the degree constraints into the objective with penalties ``pi``
  gives, for any ``pi``::

      L_k(pi) = MSF_k(c_ij + pi_i + pi_j) + 2 * (sum of the k smallest c_0i + pi_i) - 2 sum(pi)

  (``MSF_k``: the minimum spanning forest with ``k`` components, the MST less its ``k - 1``
  heaviest edges; taking each depot edge twice relaxes "at most twice, distinct ends"), a
  lower bound on the total length of every solution with ``k`` tours. Such a solution's
  makespan is at least its total over ``k``, so ``min_{k <= min(m, n)} L_k(pi) / k`` bounds
  the makespan of every solution: no assumption on which robots are used. Subgradient ascent
  on ``pi`` (the classic 1-tree / m-tree bound) tightens it; every iterate is a valid bound
  and the best one is kept.

What is bounded: the makespan (the max tour length: durations equal lengths on the paper's
problem, unit speeds and no service times), and the objective ``w * max + (1 - w) * mean``
through ``w * makespan_bound + (1 - w) * min_k L_k(pi) / m`` (the mean is the total over all
``m`` robots, and every solution's total is at least ``min_k L_k``). Problems with travel-cost
matrices, speeds, service times, limits or skills get no bound (``None``): a matrix need not
obey the triangle inequality, and limits or skills may leave tasks out.

Numpy only; the minimum spanning tree is a dense Prim (``O(n^2)`` per ascent step, tens of
milliseconds at n = 2000), and the few hundred steps are cached by the benchmark.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..core import Objective, Problem

#: Bump when the method or its defaults change: cached bounds of another version are ignored.
BOUND_VERSION = 1


@dataclass(frozen=True)
class BoundParams:
    """The subgradient ascent: ``iterations`` steps of size ``step_scale * L * gap / |g|^2``
    (Polyak's step against the target ``(1 + gap) * L``), the scale halved after ``patience``
    steps without a better bound; it stops early once the scale falls below ``min_scale``."""

    iterations: int = 200
    step_scale: float = 1.0
    gap: float = 0.1
    patience: int = 5
    min_scale: float = 1e-4

    def __post_init__(self) -> None:
        if self.iterations < 0:
            raise ValueError(f"iterations must be >= 0, got {self.iterations}")
        for name in ("step_scale", "gap", "min_scale"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        if self.patience < 1:
            raise ValueError(f"patience must be >= 1, got {self.patience}")


@dataclass(frozen=True)
class InstanceBound:
    """The lower bounds of one instance (lengths in the problem's units)."""

    farthest_round_trip: float
    #: ``max over iterates of min_k L_k(pi) / k`` (single depot), else None
    lagrangian: float | None
    #: the plain forest bound: the same at ``pi = 0`` (no penalties)
    forest: float | None
    #: the makespan bound: the larger of the above
    makespan: float
    #: lower bound on every solution's total length (``min_k L_k``), single depot only
    total: float | None
    #: the objective's bound at the service's default weight, where ``total`` exists
    objective: float | None
    iterations: int
    seconds: float


def applies(problem: Problem) -> bool:
    """Coordinates only, and the paper's robots (unit speeds, no service, limits or skills)."""
    return problem.costs is None and problem.constraints.trivial


def single_depot(problem: Problem) -> bool:
    """Every robot starts and ends at one depot on a closed tour."""
    depots = problem.depots
    return bool(
        not problem.open_tour.any()
        and np.array_equal(problem.ends, depots)
        and np.all(depots == depots[0])
    )


def _distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    delta = a[:, None, :] - b[None, :, :]
    return np.asarray(np.hypot(delta[..., 0], delta[..., 1]))


def farthest_round_trip(problem: Problem) -> float:
    """``max_t min_j (d(start_j, t) + d(t, end_j))`` (no way back for an open tour), and at
    least every closed robot's own start -> end leg."""
    closed = (~problem.open_tour).astype(np.float64)
    legs = np.hypot(*(problem.depots - problem.ends).T) * closed
    bound = float(legs.max())
    if problem.num_tasks:
        out = _distances(problem.depots, problem.tasks)
        back = _distances(problem.ends, problem.tasks) * closed[:, None]
        bound = max(bound, float((out + back).min(axis=0).max()))
    return bound


def _mst(costs: np.ndarray, penalties: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Prim on the dense penalized costs ``c_ij + p_i + p_j``: the n - 1 edges (u, v, weight)."""
    n = len(penalties)
    blocked = penalties.copy()  # penalties, +inf where a node is already in the tree
    blocked[0] = np.inf
    key = costs[0] + blocked + penalties[0]
    parent = np.zeros(n, dtype=np.int64)
    heads = np.empty(n - 1, dtype=np.int64)
    tails = np.empty(n - 1, dtype=np.int64)
    weights = np.empty(n - 1)
    for step in range(n - 1):
        v = int(np.argmin(key))
        heads[step], tails[step], weights[step] = parent[v], v, key[v]
        blocked[v] = np.inf
        key[v] = np.inf
        row = costs[v] + blocked
        row += penalties[v]
        better = row < key
        np.copyto(key, row, where=better)
        np.copyto(parent, v, where=better)
    return heads, tails, weights


@dataclass(frozen=True)
class _Relaxation:
    """The relaxed problem solved at one ``pi``: every ``L_k`` and the degrees at ``k``."""

    values: np.ndarray  # L_k(pi) for k = 1..k_max
    degrees: np.ndarray  # each task's degree in the relaxed structure with k = k_max


def _relax(costs: np.ndarray, depot: np.ndarray, penalties: np.ndarray, k_max: int) -> _Relaxation:
    n = len(penalties)
    heads, tails, weights = _mst(costs, penalties)
    order = np.argsort(weights)  # ascending: the k - 1 heaviest are the last ones
    sorted_weights = weights[order]
    # forest with k components = the MST less its k - 1 heaviest edges
    prefix = np.concatenate([[0.0], np.cumsum(sorted_weights)])
    forests = prefix[n - np.arange(1, k_max + 1)]  # n - k edges kept
    depot_costs = depot + penalties
    nearest = np.argsort(depot_costs, kind="stable")[:k_max]
    depot_sums = np.cumsum(depot_costs[nearest])
    values = forests + 2.0 * depot_sums - 2.0 * penalties.sum()
    kept = order[: n - k_max]
    degrees = np.bincount(heads[kept], minlength=n) + np.bincount(tails[kept], minlength=n)
    degrees[nearest] += 2
    return _Relaxation(values=values, degrees=degrees)


def lagrangian_bound(
    depot: np.ndarray, tasks: np.ndarray, num_robots: int, params: BoundParams | None = None
) -> tuple[float, float, float, int]:
    """(makespan bound, total bound, plain forest bound, iterations run) for a single depot."""
    params = params or BoundParams()
    n = len(tasks)
    k_max = min(num_robots, n)
    ks = np.arange(1, k_max + 1)
    costs = _distances(tasks, tasks)
    to_depot = np.hypot(*(tasks - depot).T)
    penalties = np.zeros(n)
    relaxed = _relax(costs, to_depot, penalties, k_max)
    forest = float((relaxed.values / ks).min())
    best, best_total = forest, float(relaxed.values.min())
    scale, stall, iterations = params.step_scale, 0, 0
    while iterations < params.iterations and scale >= params.min_scale:
        subgradient = relaxed.degrees - 2.0
        norm = float(subgradient @ subgradient)
        if norm == 0.0:  # every task has degree 2: nothing left to tighten
            break
        current = float(relaxed.values[-1])
        penalties = penalties + scale * params.gap * abs(current) / norm * subgradient
        relaxed = _relax(costs, to_depot, penalties, k_max)
        iterations += 1
        value = float((relaxed.values / ks).min())
        best_total = max(best_total, float(relaxed.values.min()))
        if value > best * (1.0 + 1e-9):
            best, stall = value, 0
        else:
            stall += 1
            if stall >= params.patience:
                scale, stall = scale / 2.0, 0
    return best, best_total, forest, iterations


def instance_bound(problem: Problem, params: BoundParams | None = None) -> InstanceBound | None:
    """The instance's bounds, or None where no bound is claimed (see ``applies``)."""
    if not applies(problem):
        return None
    started = time.perf_counter()
    trip = farthest_round_trip(problem)
    lagrangian = forest = total = objective = None
    iterations = 0
    if single_depot(problem) and problem.num_tasks >= 2:
        lagrangian, total, forest, iterations = lagrangian_bound(
            problem.depots[0], problem.tasks, problem.num_robots, params
        )
    makespan = max(trip, lagrangian or 0.0)
    if total is not None:
        w = Objective().makespan_weight
        objective = w * makespan + (1.0 - w) * total / problem.num_robots
    return InstanceBound(
        farthest_round_trip=trip,
        lagrangian=lagrangian,
        forest=forest,
        makespan=makespan,
        total=total,
        objective=objective,
        iterations=iterations,
        seconds=time.perf_counter() - started,
    )


def problem_key(problem: Problem, params: BoundParams) -> str:
    """What a cached bound is valid for: the instance's data, the method and its settings."""
    digest = hashlib.sha256()
    for array in (problem.depots, problem.tasks, problem.ends, problem.open_tour):
        digest.update(np.ascontiguousarray(array).tobytes())
    digest.update(json.dumps([BOUND_VERSION, asdict(params)], sort_keys=True).encode())
    return digest.hexdigest()[:32]


class BoundCache:
    """Bounds kept in one JSON file (``path``), keyed by ``problem_key``: a rerun of the
    benchmark reads them instead of running the ascent again."""

    def __init__(self, path: Path | None, params: BoundParams | None = None) -> None:
        self.path = path
        self.params = params or BoundParams()
        self._entries: dict[str, dict[str, float | int | None]] = {}
        if path is not None and path.exists():
            try:
                self._entries = json.loads(path.read_text())
            except ValueError:
                self._entries = {}  # a broken cache is recomputed, never trusted
        self.computed = 0

    def get(self, problem: Problem) -> InstanceBound | None:
        if not applies(problem):
            return None
        key = problem_key(problem, self.params)
        entry = self._entries.get(key)
        if entry is not None:
            return InstanceBound(**entry)  # type: ignore[arg-type]
        bound = instance_bound(problem, self.params)
        assert bound is not None
        self._entries[key] = asdict(bound)
        self.computed += 1
        return bound

    def save(self) -> None:
        if self.path is None or not self.computed:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_text(json.dumps(self._entries, indent=0, sort_keys=True) + "\n")
