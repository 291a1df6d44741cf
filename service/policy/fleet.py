"""What the policy reads of a real fleet beyond coordinates, in the canonical frame.

The paper's tokens are ``[token, x~, y~]`` (``core.normalize``). A request from a fleet also
carries speeds, ends or open tours, range and duration limits, shifts, service times, time
windows, skills and travel-cost matrices; this module turns them into

* ``FLEET_COLUMNS`` more columns per node (``node_columns``), laid out in ``NODE_LAYOUT``:
  robot columns (zero on task rows), task columns (zero on robot rows), matrix columns;
* two per (task, robot) terms for the decoder (``task_robot_terms``): how much more the leg
  from the robot's start to the task, and from the task to the robot's end, costs than the
  canonical distance to the robot's depot that the decoder's distance bias already knows;
* the skill mask (``skill_mask``): ``allowed[i, j]``, robot ``j`` may serve task ``i``.

Every column is **zero for the paper's problem** (unit speeds, closed tours, no limit, no
window, no skill, no matrix), so a network whose weights on these columns are zero behaves
exactly as one that never had them: that is how an older checkpoint is migrated
(``checkpoint``) and where training warm-starts from.

Frame: lengths are divided by the diameter, as the coordinates are (``graph.frame`` is the
rotation over the diameter, so its scale is ``sqrt(|det frame|)``); times are lengths over a
speed, so they are divided by the same diameter. A shifted, scaled, rotated or mirrored copy of
a problem (``Problem.transformed`` scales limits, service times, shifts and windows with the
map) therefore gets the same columns. Unbounded quantities are squashed: ``x / (1 + x)``
for what is 0 by default (a service time, a window's opening), ``1 / (1 + x)`` for what is
infinite by default (a limit, a window's closing), so the default is 0 either way.

Loads (``core.constraints``: capacities, deliveries, pickups, shipments) fill
``LOAD_SLOTS`` load slots, the most binding load dimensions first (``load_dimensions``), so
that a request's dimension order does not matter and a network of fixed width reads any
``D``; the decoder's capacity mask (``policy.loads``) checks every dimension. Per slot a
robot carries its capacity over the fleet's largest finite one in that dimension, an explicit
``unlimited`` flag (its capacity column is then 0), and ``fill``: the dimension's total
carried amount over ``m`` times its capacity, squashed (how full a fair share would make it;
0 when unlimited). A task carries per slot what it drops and what it loads over that same
largest capacity (``drop``, ``load``: a plain task's delivery and pickup; a shipment's amount
as its pickup node's load and its delivery node's drop), the two shipment flags, and the
canonical offset to its partner node (both nodes of a shipment see where the other is).
Amounts are not lengths: the frame leaves them alone, and every load column is 0 without
loads, so the paper's problem still reads all zeros.

Format 3 of the checkpoints had one zero slot per robot and five per task in place of these
(``FORMAT_3_LAYOUT``, ``FORMAT_3_SLOTS``); ``checkpoint`` migrates such a network with zero
weights on every load column, which computes exactly what it did.
"""

from __future__ import annotations

import numpy as np

from ..core.normalize import NormalizedGraph
from ..core.problem import Problem

PLAIN_ROBOT_COLUMNS = (
    "log_speed",
    "end_dx",  # canonical end minus canonical start (0: back to the start)
    "end_dy",
    "open_tour",
    "range_limit",  # 1 / (1 + max_distance~): 0 without a limit
    "duration_limit",  # 1 / (1 + max_duration~)
    "shift_start",  # s / (1 + s)
    "shift_end",  # 1 / (1 + e)
    "skill_reach",  # share of the tasks this robot may NOT serve (0: every task)
)
#: Load dimensions the network reads (the most binding ones, ``load_dimensions``).
LOAD_SLOTS = 2
ROBOT_LOAD_COLUMNS = ("capacity", "unlimited", "fill")
ROBOT_COLUMNS: tuple[str, ...] = PLAIN_ROBOT_COLUMNS + tuple(
    f"{name}{k}" for k in range(LOAD_SLOTS) for name in ROBOT_LOAD_COLUMNS
)
PLAIN_TASK_COLUMNS = (
    "service_time",  # s / (1 + s)
    "window_open",  # earliest opening, e / (1 + e)
    "window_close",  # latest closing, 1 / (1 + l)
    "window_count",  # windows beyond the first, / (1 + that)
    "skill_reach",  # share of the robots that may NOT serve this task
    "shipment_pickup",  # 1 on a shipment's pickup node
    "shipment_delivery",  # 1 on a shipment's delivery node
    "partner_dx",  # canonical offset to the shipment's other node (0: a plain task)
    "partner_dy",
)
TASK_LOAD_COLUMNS = ("drop", "load")
TASK_COLUMNS: tuple[str, ...] = PLAIN_TASK_COLUMNS + tuple(
    f"{name}{k}" for k in range(LOAD_SLOTS) for name in TASK_LOAD_COLUMNS
)
MATRIX_COLUMNS = (
    "has_matrix",
    "start_detour",  # log(matrix cost from the nearest start / canonical distance)
    "end_detour",  # log(matrix cost to the nearest end / canonical distance)
    "neighbour_detour",  # log(round-trip cost to the k nearest by it / Euclidean)
)
MATRIX_COLUMNS_NAMED = tuple(f"matrix.{c}" for c in MATRIX_COLUMNS)
NODE_LAYOUT = (
    tuple(f"robot.{c}" for c in ROBOT_COLUMNS)
    + tuple(f"task.{c}" for c in TASK_COLUMNS)
    + MATRIX_COLUMNS_NAMED
)
FLEET_COLUMNS = len(NODE_LAYOUT)
#: The columns that carry loads and the pickup-delivery pairing: a network whose weights on
#: every one of them are zero reads no loads (``network.reads_columns``), whatever its format.
LOAD_COLUMNS = (
    tuple(f"robot.{name}{k}" for k in range(LOAD_SLOTS) for name in ROBOT_LOAD_COLUMNS)
    + tuple(f"task.{name}{k}" for k in range(LOAD_SLOTS) for name in TASK_LOAD_COLUMNS)
    + tuple(f"task.{c}" for c in PLAIN_TASK_COLUMNS if c.startswith(("shipment_", "partner_")))
)
#: The fleet columns of checkpoint format 3, in its order: the load and pairing inputs were
#: slots there (``FORMAT_3_SLOTS``), zero on every input it ever saw.
FORMAT_3_LAYOUT = (
    tuple(
        f"robot.{c}"
        for c in (
            "log_speed",
            "end_dx",
            "end_dy",
            "open_tour",
            "range_limit",
            "duration_limit",
            "shift_start",
            "shift_end",
            "skill_reach",
            "capacity",
        )
    )
    + tuple(
        f"task.{c}"
        for c in (
            "service_time",
            "window_open",
            "window_close",
            "window_count",
            "skill_reach",
            "demand",
            "pickup",
            "delivery",
            "partner_dx",
            "partner_dy",
        )
    )
    + MATRIX_COLUMNS_NAMED
)
FORMAT_3_SLOTS = frozenset(
    ("robot.capacity", "task.demand", "task.pickup", "task.delivery")
    + ("task.partner_dx", "task.partner_dy")
)
#: Relative amounts (over the fleet's largest finite capacity) are clipped to this.
AMOUNT_CLIP = 4.0
#: Per (task, robot) terms of the decoder (``task_robot_terms``).
TASK_ROBOT_TERMS = 2
#: Neighbours of the round-trip-cost neighbourhood of ``matrix.neighbour_detour``.
MATRIX_NEIGHBOURS = 10
#: Round-trip costs (canonical) are compared on this grid when picking those neighbours.
NEIGHBOUR_RESOLUTION = 1e-9
# Round-trip steps beyond this (and the diagonal's infinity) compare as equal: times n they
# stay far inside int64.
_MAX_STEPS = 1e12
#: Detour logarithms are clipped to this magnitude (a factor of ~20).
DETOUR_CLIP = 3.0
# Below this (canonical) length a detour ratio is not taken: the task sits on the depot.
_TINY = 1e-9

_ROBOT = 0
_TASK = len(ROBOT_COLUMNS)
_MATRIX = _TASK + len(TASK_COLUMNS)


def frame_scale(graph: NormalizedGraph) -> float:
    """Canonical units per input unit (1 / the diameter); 0 for a degenerate map."""
    return float(np.sqrt(abs(np.linalg.det(np.asarray(graph.frame, dtype=np.float64)))))


def _rising(value: np.ndarray) -> np.ndarray:
    """0 at 0, towards 1 at infinity."""
    value = np.maximum(np.asarray(value, dtype=np.float64), 0.0)
    with np.errstate(invalid="ignore"):  # inf / inf, replaced by 1
        return np.where(np.isfinite(value), value / (1.0 + value), 1.0)


def _falling(value: np.ndarray) -> np.ndarray:
    """1 at 0, 0 at infinity (no limit)."""
    value = np.maximum(np.asarray(value, dtype=np.float64), 0.0)
    return np.where(np.isfinite(value), 1.0 / (1.0 + value), 0.0)


def skill_mask(problem: Problem) -> np.ndarray:
    """(n, m) robot j may serve task i. A task no robot may serve is left unmasked (the repair
    leaves it out and says why), so every row of the decoder keeps a finite probability."""
    rules = problem.constraints
    if not rules.has_skills:
        return np.ones((problem.num_tasks, problem.num_robots), dtype=bool)
    allowed = np.array(rules.allowed, dtype=bool)
    allowed[~allowed.any(axis=1)] = True
    return allowed


def _detour(cost: np.ndarray, euclid: np.ndarray) -> np.ndarray:
    ratio = np.log(np.maximum(cost, _TINY) / np.maximum(euclid, _TINY))
    ratio = np.where((cost < _TINY) & (euclid < _TINY), 0.0, ratio)
    return np.clip(ratio, -DETOUR_CLIP, DETOUR_CLIP)


def node_columns(problem: Problem, graph: NormalizedGraph) -> np.ndarray:
    """(n + m, FLEET_COLUMNS) the fleet columns of every node, tasks first (``NODE_LAYOUT``)."""
    n, m = problem.num_tasks, problem.num_robots
    rules = problem.constraints
    out = np.zeros((n + m, FLEET_COLUMNS), dtype=np.float64)
    scale = frame_scale(graph)
    robots, tasks = slice(n, n + m), slice(0, n)
    # robots
    out[robots, _ROBOT + 0] = np.log(rules.speed)
    if problem.free_ends and problem.costs is None:
        offset = graph.to_canonical(problem.ends) - graph.canonical_points[n:]
        out[robots, _ROBOT + 1 : _ROBOT + 3] = offset * (~problem.open_tour)[:, None]
    out[robots, _ROBOT + 3] = problem.open_tour.astype(np.float64)
    if scale > 0:
        out[robots, _ROBOT + 4] = _falling(rules.max_distance * scale)
        out[robots, _ROBOT + 5] = _falling(rules.max_duration * scale)
        if rules.has_shifts:
            out[robots, _ROBOT + 6] = _rising(rules.shift[:, 0] * scale)
            out[robots, _ROBOT + 7] = _falling(rules.shift[:, 1] * scale)
    allowed = skill_mask(problem)
    if rules.has_skills and n:
        out[robots, _ROBOT + 8] = 1.0 - allowed.mean(axis=0)
        out[tasks, _TASK + 4] = 1.0 - allowed.mean(axis=1)
    # tasks
    if scale > 0 and n:
        out[tasks, _TASK + 0] = _rising(rules.service_time * scale)
        if rules.has_windows:
            windows = rules.time_windows
            real = np.isfinite(windows[:, :, 0])
            out[tasks, _TASK + 1] = _rising(windows[:, 0, 0] * scale)
            last = np.maximum(real.sum(axis=1) - 1, 0)
            out[tasks, _TASK + 2] = _falling(windows[np.arange(n), last, 1] * scale)
            out[tasks, _TASK + 3] = _rising(last.astype(np.float64))
    if rules.has_pairs and n:
        role = rules.role
        out[tasks, _TASK + 5] = role == 1
        out[tasks, _TASK + 6] = role == 2
        paired = np.flatnonzero(rules.pair >= 0)
        points = graph.canonical_points
        out[paired, _TASK + 7 : _TASK + 9] = points[rules.pair[paired]] - points[paired]
    if rules.num_dimensions:
        _load_columns(problem, out)
    if problem.costs is not None and n and scale > 0:
        out[:, _MATRIX + 0] = 1.0
        out[tasks, _MATRIX + 1 : _MATRIX + 4] = _matrix_detours(problem, graph, scale)
    return out.astype(np.float32)


def carried(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """(n, D) what each task drops and what it loads: a plain task's delivery and pickup, a
    shipment's amount as the load of its pickup node and the drop of its delivery node."""
    rules = problem.constraints
    role = rules.role[:, None]
    drop = np.where(role == 0, rules.delivery, np.where(role == 2, rules.amount, 0.0))
    load = np.where(role == 0, rules.pickup, np.where(role == 1, rules.amount, 0.0))
    return drop, load


def load_dimensions(problem: Problem) -> list[int]:
    """The load dimensions the network reads, at most LOAD_SLOTS: those with a finite
    capacity somewhere and something carried, the most binding first (the larger of the
    dimension's total drops and total loads over the sum of its finite capacities; ties to the
    lower index)."""
    rules = problem.constraints
    if rules.num_dimensions == 0 or problem.num_tasks == 0:
        return []
    drop, load = carried(problem)
    capacity = rules.capacity
    finite = np.isfinite(capacity)
    total = np.maximum(drop.sum(axis=0), load.sum(axis=0))
    room = np.where(finite, capacity, 0.0).sum(axis=0)
    tightness = np.where(room > 0, total / np.maximum(room, 1e-300), np.inf)
    useful = finite.any(axis=0) & (total > 0)
    ranked = sorted(np.flatnonzero(useful).tolist(), key=lambda d: (-tightness[d], d))
    return ranked[:LOAD_SLOTS]


def _load_columns(problem: Problem, out: np.ndarray) -> None:
    """The load slots of robots and tasks (module docstring), in place."""
    n, m = problem.num_tasks, problem.num_robots
    rules = problem.constraints
    drop, load = carried(problem)
    for k, d in enumerate(load_dimensions(problem)):
        capacity = rules.capacity[:, d]
        finite = np.isfinite(capacity)
        largest = float(capacity[finite].max())
        total = max(float(drop[:, d].sum()), float(load[:, d].sum()))
        robot = n + np.arange(m)
        column = _ROBOT + len(PLAIN_ROBOT_COLUMNS) + k * len(ROBOT_LOAD_COLUMNS)
        if largest > 0:
            out[robot, column] = np.where(finite, capacity / largest, 0.0)
        out[robot, column + 1] = ~finite
        share = total / m
        with np.errstate(divide="ignore"):
            fill = np.where(finite, share / np.maximum(capacity, 0.0), 0.0)
        out[robot, column + 2] = _rising(fill)  # an empty capacity: inf, squashed to 1
        column = _TASK + len(PLAIN_TASK_COLUMNS) + k * len(TASK_LOAD_COLUMNS)
        for offset, amounts in enumerate((drop[:, d], load[:, d])):
            if largest > 0:
                relative = np.minimum(amounts / largest, AMOUNT_CLIP)
            else:  # no robot carries anything: what is carried is over every capacity
                relative = np.where(amounts > 0, AMOUNT_CLIP, 0.0)
            out[:n, column + offset] = relative


def _matrix_detours(problem: Problem, graph: NormalizedGraph, scale: float) -> np.ndarray:
    """(n, 3) per task: start, end and neighbourhood detour of the matrix over the canonical
    coordinates (for a request given as coordinates these are the true positions; for a
    matrix-only request the embedding, which a one-way aisle map bends a lot)."""
    n, m = problem.num_tasks, problem.num_robots
    points = graph.canonical_points
    task_nodes, depot_nodes = np.arange(n), n + np.arange(m)
    euclid = np.hypot(*(points[:n, None, :] - points[None, n:, :]).transpose(2, 0, 1))
    from_start = problem.node_distances(depot_nodes[None, :], task_nodes[:, None]) * scale
    to_end = problem.node_distances(task_nodes[:, None], depot_nodes[None, :]) * scale
    nearest = euclid.min(axis=1)
    closed = ~problem.open_tour
    ends = to_end[:, closed].min(axis=1) if closed.any() else np.zeros(n)
    result = np.zeros((n, 3))
    result[:, 0] = _detour(from_start.min(axis=1), nearest)
    result[:, 1] = _detour(ends, nearest) if closed.any() else 0.0
    if n > 1:
        assert problem.costs is not None
        block = problem.costs.node_block(task_nodes)  # tasks are entered where they are left
        round_trip = block + block.T
        round_trip *= scale
        np.fill_diagonal(round_trip, np.inf)
        k = min(MATRIX_NEIGHBOURS, n - 1)
        # ties (tasks at one pick position, an aisle's equal spacings) go to the lower index,
        # decided on a grid so that float noise cannot pick other neighbours in a scaled copy
        steps = round_trip / NEIGHBOUR_RESOLUTION
        np.rint(steps, out=steps)
        np.minimum(steps, _MAX_STEPS, out=steps)
        keys = steps.astype(np.int64)
        keys *= n
        keys += np.arange(n)[None, :]  # unique keys: the index breaks ties
        picked = np.argpartition(keys, k - 1, axis=1)[:, :k]
        rows = np.arange(n)[:, None]
        straight = 2.0 * np.hypot(*(points[:n][picked] - points[:n][:, None, :]).transpose(2, 0, 1))
        result[:, 2] = _detour(round_trip[rows, picked].mean(axis=1), straight.mean(axis=1))
    return result


def task_robot_terms(problem: Problem, graph: NormalizedGraph) -> np.ndarray:
    """(n, m, TASK_ROBOT_TERMS): per task and robot, the canonical cost of the leg from the
    robot's start to the task and from the task to its end (0 into an open tour's end), each
    minus the canonical distance between the task and the robot's depot. Zero for closed tours
    on coordinates; the ends, open tours and matrices are what they add."""
    n, m = problem.num_tasks, problem.num_robots
    terms = np.zeros((n, m, TASK_ROBOT_TERMS), dtype=np.float64)
    scale = frame_scale(graph)
    if n == 0 or scale == 0 or not (problem.free_ends or problem.costs is not None):
        return terms.astype(np.float32)
    points = graph.canonical_points
    euclid = np.hypot(*(points[:n, None, :] - points[None, n:, :]).transpose(2, 0, 1))
    task_nodes, depot_nodes = np.arange(n), n + np.arange(m)
    from_start = problem.node_distances(depot_nodes[None, :], task_nodes[:, None]) * scale
    to_end = problem.node_distances(task_nodes[:, None], depot_nodes[None, :]) * scale
    terms[..., 0] = from_start - euclid
    terms[..., 1] = to_end - euclid
    return terms.astype(np.float32)
