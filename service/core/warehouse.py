"""Seeded warehouse maps: travel costs along aisles, not straight lines.

A rectangular block of ``aisles`` parallel aisles (vertical, ``aisle_spacing`` apart), each
with ``slots`` pick positions ``slot_spacing`` apart, joined by cross-aisles at the bottom, at
the top and through the middle; docks (where robots start and end) sit below the bottom
cross-aisle. Robots drive on this graph only, so the cost between two shelves in different
aisles is the walk down (or up) one aisle, along a cross-aisle and into the other: nothing
like the straight line between them. With ``one_way`` a share of the aisles may only be
driven in one direction (alternating up and down, as in many automated warehouses), which
makes the costs asymmetric.

Costs are all-pairs shortest paths on that graph (Floyd-Warshall in numpy; a few hundred
nodes). ``warehouse_problem`` draws tasks at pick positions (several picks at one shelf are
allowed) and places robots at docks, and returns a ``Problem`` whose ``costs`` hold the
matrix and whose coordinates are the nodes' real positions in the building.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InvalidParameterError
from .problem import Problem
from .travel import TravelCosts


@dataclass(frozen=True)
class WarehouseLayout:
    aisles: int = 10
    slots: int = 20  # pick positions per aisle
    aisle_spacing: float = 3.0
    slot_spacing: float = 1.0
    docks: int = 4
    one_way_share: float = 0.0  # share of aisles that are one-way (0 = all two-way)

    def __post_init__(self) -> None:
        if self.aisles < 1 or self.slots < 2 or self.docks < 1:
            raise InvalidParameterError("a warehouse needs >= 1 aisle, >= 2 slots and >= 1 dock")
        if not (self.aisle_spacing > 0 and self.slot_spacing > 0):
            raise InvalidParameterError("spacings must be positive")
        if not 0.0 <= self.one_way_share <= 1.0:
            raise InvalidParameterError("one_way_share must be in [0, 1]")


@dataclass(frozen=True)
class WarehouseMap:
    coordinates: np.ndarray  # (L, 2) positions of every graph node
    costs: np.ndarray  # (L, L) shortest-path costs, costs[a, b] from a to b
    pick_nodes: np.ndarray  # node indices of pick positions
    dock_nodes: np.ndarray  # node indices of docks
    edges: list[tuple[int, int]]  # directed edges (for drawing the map)


def shortest_paths(weights: np.ndarray) -> np.ndarray:
    """All-pairs shortest path lengths (Floyd-Warshall); ``inf`` marks a missing edge."""
    distance = np.array(weights, dtype=np.float64)
    np.fill_diagonal(distance, 0.0)
    for k in range(len(distance)):
        np.minimum(distance, distance[:, k : k + 1] + distance[k : k + 1, :], out=distance)
    return distance


def build_warehouse(layout: WarehouseLayout, rng: np.random.Generator) -> WarehouseMap:
    """The aisle graph of ``layout``; which aisles are one-way is drawn from ``rng``."""
    a, s = layout.aisles, layout.slots
    # Aisle nodes: aisle i, row r (r = 0 bottom cross-aisle ... s + 1 top cross-aisle); the
    # middle cross-aisle runs through row (s + 1) // 2.
    rows = s + 2
    xs = np.arange(a) * layout.aisle_spacing
    ys = np.arange(rows) * layout.slot_spacing
    grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)

    def node(i: int, r: int) -> int:
        return i * rows + r

    dock_x = np.linspace(xs[0], xs[-1], layout.docks) if a > 1 else np.zeros(layout.docks)
    docks = np.stack([dock_x, np.full(layout.docks, -2.0 * layout.slot_spacing)], axis=1)
    coordinates = np.concatenate([grid, docks])
    count = len(coordinates)
    weights = np.full((count, count), np.inf)
    edges: list[tuple[int, int]] = []

    def connect(u: int, v: int, both: bool = True) -> None:
        length = float(np.hypot(*(coordinates[u] - coordinates[v])))
        weights[u, v] = min(weights[u, v], length)
        edges.append((u, v))
        if both:
            weights[v, u] = min(weights[v, u], length)
            edges.append((v, u))

    one_way = np.zeros(a, dtype=bool)
    if layout.one_way_share > 0:
        chosen = rng.choice(a, size=int(round(layout.one_way_share * a)), replace=False)
        one_way[chosen] = True
    middle = (s + 1) // 2
    for i in range(a):
        upward = i % 2 == 0  # one-way aisles alternate their direction
        for r in range(rows - 1):
            u, v = node(i, r), node(i, r + 1)
            if one_way[i]:
                connect(*(u, v) if upward else (v, u), both=False)
            else:
                connect(u, v)
    for i in range(a - 1):
        for r in (0, middle, rows - 1):  # cross-aisles: always two-way
            connect(node(i, r), node(i + 1, r))
    nearest_aisle = np.abs(dock_x[:, None] - xs[None, :]).argmin(axis=1)
    for d, i in enumerate(nearest_aisle):
        connect(len(grid) + d, node(int(i), 0))
    costs = shortest_paths(weights)
    if not np.isfinite(costs).all():  # one-way aisles always have cross-aisles at both ends
        raise InvalidParameterError("the warehouse graph is not strongly connected")
    pick_rows = np.array([r for r in range(1, rows - 1) if r != middle])
    picks = np.array([node(i, int(r)) for i in range(a) for r in pick_rows])
    costs.setflags(write=False)
    return WarehouseMap(
        coordinates, costs, picks, np.arange(len(grid), count, dtype=np.int64), edges
    )


def warehouse_problem(
    rng: np.random.Generator,
    num_tasks: int,
    num_robots: int,
    layout: WarehouseLayout | None = None,
) -> tuple[Problem, WarehouseMap]:
    """Tasks at random pick positions (repeats allowed), robots spread over the docks."""
    layout = layout or WarehouseLayout()
    site = build_warehouse(layout, rng)
    task_nodes = site.pick_nodes[rng.integers(0, len(site.pick_nodes), size=num_tasks)]
    robot_nodes = site.dock_nodes[np.arange(num_robots) % len(site.dock_nodes)]
    locations = np.concatenate([task_nodes, robot_nodes]).astype(np.int64)
    problem = Problem(
        site.coordinates[robot_nodes],
        site.coordinates[task_nodes],
        TravelCosts(site.costs, locations),
    )
    return problem, site


def shortest_path_nodes(site: WarehouseMap, a: int, b: int) -> list[int]:
    """The graph nodes of a shortest path from node ``a`` to node ``b`` (both included), along
    the directed edges of ``site``: from each node, the next one is a neighbour ``v`` with
    ``edge(u, v) + costs[v, b] == costs[u, b]`` (for drawing routes along the aisles)."""
    coordinates, costs = site.coordinates, site.costs
    neighbours: dict[int, list[int]] = {}
    for u, v in site.edges:
        neighbours.setdefault(u, []).append(v)
    tolerance = 1e-9 * max(1.0, float(costs.max()))
    path = [int(a)]
    while path[-1] != b:
        u = path[-1]
        remaining = float(costs[u, b])
        step = next(
            (
                v
                for v in neighbours.get(u, [])
                if abs(
                    float(np.hypot(*(coordinates[u] - coordinates[v]))) + costs[v, b] - remaining
                )
                <= tolerance
            ),
            None,
        )
        if step is None or len(path) > len(coordinates):
            raise InvalidParameterError(f"no shortest path from node {a} to node {b}")
        path.append(int(step))
    return path
