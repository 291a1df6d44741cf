"""Seeded pickup-and-delivery families, built as the requests a delivery fleet would send.

Every instance is an ``/allocate`` request body (a plain dict with the contract's field names:
``shipments``, ``robots[].capacity``, ``amount``, ``pickup`` / ``delivery`` with ``location``
or ``location_index`` and ``time_windows``), so the benchmark solves exactly what a client
can send: the problem comes from the API's own parsing (``shipment_problem``), and the
independent validator re-reads loads, pairing and precedence from this body.

Every shipment carries one tote (``amount: [1]``); a family's capacity is what a robot can
carry at once: ``1`` (one tote at a time: every pickup is followed by its own drop), ``3``,
or unlimited (no ``capacity`` and no ``amount``: pairing and precedence alone). The
instances of one family and size are the same for every capacity (same seed), so a table
shows what the capacity costs on the same stops.

* ``uniform``: depot, pickups and drops uniform in the unit square;
* ``clustered`` (Li & Lim style): the pickups in one cluster, the drops in another (Gaussian
  around two centres at least ``CLUSTER_SEPARATION`` apart, clipped to the unit square), the
  depot uniform: a dock-to-line flow where every tote crosses the floor;
* ``windows``: the ``uniform`` stops with a time window on every pickup and every drop,
  ``WINDOW_SHARE`` of the reference horizon wide, drawn around a feasible reference
  schedule (below);
* ``warehouse``: a seeded aisle map (``core.warehouse``), robots at the docks, travel costs
  the shortest paths along the aisles sent as ``matrices.distances``; half of the
  shipments are picks (a shelf to a dock), half put-aways (a dock to a shelf).

The reference schedule of ``windows``: the shipments sorted by the angle of their pickup
around the depot, cut into ``m`` equal runs (a sweep), each robot serving its run one
shipment at a time (pickup, then its drop) in that order. It keeps every capacity (one tote
on board at most), so every window set has a plan that serves every shipment; every window
is placed uniformly at random around the reference's service start, so that start is no
special point of its window. Every family therefore has a plan serving every shipment: the
target is 0 unassigned.

Instance ``k`` of a set depends only on the set's seed and ``k``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core import Problem

SHIPMENT_FAMILIES = ("uniform", "clustered", "windows", "warehouse")
#: (shipments, robots) of the uniform and clustered families at every capacity
SHIPMENT_SIZES = ((50, 5), (100, 10))
#: capacities of a robot in totes; None: unlimited (no capacity, no amounts)
CAPACITIES: tuple[int | None, ...] = (1, 3, None)
#: the window and warehouse sets: one size and one capacity each
SINGLE_SET_SIZE = (50, 5)
SINGLE_SET_CAPACITY = 3

#: clustered: standard deviation of each cluster and the least distance of the two centres
CLUSTER_SPREAD = 0.07
CLUSTER_SEPARATION = 0.4
#: windows: width of every window as a share of the reference schedule's horizon
WINDOW_SHARE = 0.4
#: warehouse: the building (10 aisles x 20 slots, one dock per robot)
WAREHOUSE_AISLES = 10
WAREHOUSE_SLOTS = 20
PUT_AWAY_SHARE = 0.5


def capacity_name(capacity: int | None) -> str:
    """``cap1``, ``cap3``, ``capinf``: the suffix of a set's name."""
    return "capinf" if capacity is None else f"cap{capacity}"


def _robots(
    starts: list[list[float]] | list[int], capacity: int | None, indexed: bool
) -> list[dict[str, Any]]:
    robots = []
    for j, start in enumerate(starts):
        robot: dict[str, Any] = {"id": f"r{j}"}
        robot["depot_index" if indexed else "depot"] = start
        if capacity is not None:
            robot["capacity"] = [capacity]
        robots.append(robot)
    return robots


def _stop(where: list[float] | int, indexed: bool) -> dict[str, Any]:
    return {"location_index": where} if indexed else {"location": where}


def _shipments(
    pickups: list[Any], drops: list[Any], capacity: int | None, indexed: bool
) -> list[dict[str, Any]]:
    shipments = []
    for s, (pickup, drop) in enumerate(zip(pickups, drops)):
        shipment: dict[str, Any] = {
            "id": f"s{s}",
            "pickup": _stop(pickup, indexed),
            "delivery": _stop(drop, indexed),
        }
        if capacity is not None:
            shipment["amount"] = [1]
        shipments.append(shipment)
    return shipments


def _points(array: np.ndarray) -> list[list[float]]:
    return [[float(x), float(y)] for x, y in array]


def _uniform_stops(
    rng: np.random.Generator, num_shipments: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    depot = rng.random(2)
    pickups = rng.random((num_shipments, 2))
    drops = rng.random((num_shipments, 2))
    return depot, pickups, drops


def _clustered_stops(
    rng: np.random.Generator, num_shipments: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    depot = rng.random(2)
    while True:  # rejection: the two centres at least CLUSTER_SEPARATION apart
        centres = rng.uniform(0.15, 0.85, size=(2, 2))
        if float(np.hypot(*(centres[0] - centres[1]))) >= CLUSTER_SEPARATION:
            break
    pickups = np.clip(rng.normal(centres[0], CLUSTER_SPREAD, (num_shipments, 2)), 0.0, 1.0)
    drops = np.clip(rng.normal(centres[1], CLUSTER_SPREAD, (num_shipments, 2)), 0.0, 1.0)
    return depot, pickups, drops


def reference_schedule(
    depot: np.ndarray, pickups: np.ndarray, drops: np.ndarray, num_robots: int
) -> tuple[list[list[int]], np.ndarray, np.ndarray]:
    """The windows family's feasible plan (module docstring): each robot's shipments in
    order, and each pickup's and each drop's service start (Euclidean, speed 1, no service
    time, no waiting)."""
    angles = np.arctan2(pickups[:, 1] - depot[1], pickups[:, 0] - depot[0])
    order = [int(s) for s in np.argsort(angles, kind="stable")]
    runs = [list(run) for run in np.array_split(np.array(order, dtype=np.int64), num_robots)]
    pickup_start = np.zeros(len(pickups))
    drop_start = np.zeros(len(drops))
    for run in runs:
        clock, here = 0.0, depot
        for s in run:
            clock += float(np.hypot(*(pickups[s] - here)))
            pickup_start[s] = clock
            clock += float(np.hypot(*(drops[s] - pickups[s])))
            drop_start[s] = clock
            here = drops[s]
    return [[int(s) for s in run] for run in runs], pickup_start, drop_start


def _window(rng: np.random.Generator, start: float, width: float) -> list[list[float]]:
    low = max(0.0, start - float(rng.uniform(0.0, width)))
    return [[low, low + width]]


def _windowed(
    rng: np.random.Generator,
    request: dict[str, Any],
    depot: np.ndarray,
    pickups: np.ndarray,
    drops: np.ndarray,
) -> dict[str, Any]:
    runs, pickup_start, drop_start = reference_schedule(
        depot, pickups, drops, len(request["robots"])
    )
    horizon = 0.0
    for run in runs:
        if run:
            last = run[-1]
            horizon = max(horizon, drop_start[last] + float(np.hypot(*(depot - drops[last]))))
    width = WINDOW_SHARE * max(horizon, 1e-9)
    for s, shipment in enumerate(request["shipments"]):
        shipment["pickup"]["time_windows"] = _window(rng, float(pickup_start[s]), width)
        shipment["delivery"]["time_windows"] = _window(rng, float(drop_start[s]), width)
    return request


def _warehouse_request(
    rng: np.random.Generator, num_shipments: int, num_robots: int, capacity: int | None
) -> dict[str, Any]:
    from ..core.warehouse import WarehouseLayout, build_warehouse

    layout = WarehouseLayout(aisles=WAREHOUSE_AISLES, slots=WAREHOUSE_SLOTS, docks=num_robots)
    site = build_warehouse(layout, rng)
    shelves = site.pick_nodes[rng.integers(0, len(site.pick_nodes), size=num_shipments)]
    docks = site.dock_nodes[rng.integers(0, len(site.dock_nodes), size=num_shipments)]
    put_away = rng.random(num_shipments) < PUT_AWAY_SHARE
    pickups = [int(d if p else s) for s, d, p in zip(shelves, docks, put_away)]
    drops = [int(s if p else d) for s, d, p in zip(shelves, docks, put_away)]
    starts = [int(v) for v in site.dock_nodes[np.arange(num_robots) % len(site.dock_nodes)]]
    return {
        "robots": _robots(starts, capacity, indexed=True),
        "tasks": [],
        "shipments": _shipments(pickups, drops, capacity, indexed=True),
        "matrices": {"distances": [[float(v) for v in row] for row in site.costs]},
    }


def shipment_request(
    family: str,
    rng: np.random.Generator,
    num_shipments: int,
    num_robots: int,
    capacity: int | None,
) -> dict[str, Any]:
    """One request body of ``family`` drawn from ``rng`` (module docstring)."""
    if family not in SHIPMENT_FAMILIES:
        raise ValueError(f"unknown shipment family {family!r}; choose from {SHIPMENT_FAMILIES}")
    if capacity is not None and capacity < 1:
        raise ValueError(f"a capacity must be >= 1 tote, got {capacity}")
    if family == "warehouse":
        return _warehouse_request(rng, num_shipments, num_robots, capacity)
    draw = _clustered_stops if family == "clustered" else _uniform_stops
    depot, pickups, drops = draw(rng, num_shipments)
    request: dict[str, Any] = {
        "robots": _robots([[float(depot[0]), float(depot[1])]] * num_robots, capacity, False),
        "tasks": [],
        "shipments": _shipments(_points(pickups), _points(drops), capacity, indexed=False),
    }
    if family == "windows":
        return _windowed(rng, request, depot, pickups, drops)
    return request


def shipment_requests(
    family: str,
    num_shipments: int,
    num_robots: int,
    capacity: int | None,
    count: int,
    seed: int,
) -> list[dict[str, Any]]:
    """``count`` seeded request bodies; instance ``k`` depends only on ``seed`` and ``k``
    (not on the capacity: the same stops at every capacity)."""
    children = np.random.SeedSequence(seed).spawn(count)
    return [
        shipment_request(family, np.random.default_rng(child), num_shipments, num_robots, capacity)
        for child in children
    ]


def stop_count(request: dict[str, Any]) -> int:
    """Nodes of the request's problem: its tasks plus two per shipment."""
    return len(request.get("tasks", [])) + 2 * len(request.get("shipments", []))


def shipment_problem(body: dict[str, Any]) -> Problem:
    """The problem the service solves for ``body``: validated by the API's request model and
    mapped by its own ``to_problem`` (shipment nodes after the tasks, as every client gets)."""
    from ..api.mapping import to_problem
    from ..api.schemas import AllocateRequest

    return to_problem(AllocateRequest.model_validate(body))
