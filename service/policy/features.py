"""Packs normalized graphs (core.normalize, eq. 19) into one disjoint graph for the network.

Several instances of different sizes go through the network in one forward pass: their
nodes are concatenated, neighbour indices point into the concatenation, and per-instance
context (means) and decoder keys are gathered through index tensors.

Shapes (B instances, N nodes in all, T = tasks in all, M = largest fleet, k = neighbours):
    features          (N, F)  [token, x~, y~] (eq. 19), then with fleet inputs the
                              ``fleet.NODE_LAYOUT`` columns (F = 3 + fleet.FLEET_COLUMNS)
    neighbours        (N, k)  node indices of each node's k nearest *tasks* (self excluded)
    neighbour_weight  (N, k)  1/count for real neighbours, 0 for padding (mean aggregation)
    node_graph        (N,)    instance of each node
    is_task           (N,)    True for task nodes
    task_nodes        (T,)    node index of each task, instance by instance, in task order
    robot_nodes       (B, M)  node index of each robot (padding points at node 0)
    robot_mask        (B, M)  True for real robots
    task_robot_distance (T, M) canonical distance from each task to each robot's depot
    task_robot_terms  (T, M, 2) with fleet inputs: start- and end-leg costs beyond that
                              distance (``fleet.task_robot_terms``); zeros otherwise
    task_allowed      (T, M)  the skill mask: robot j may serve task i (padding: True)
    task_polar        (T, 4)  the coarse level around each task's nearest depot: its distance
                              to it, and over the angular bin it lies in (POLAR_BINS bins,
                              smoothed with the two next ones) the share of the instance's
                              tasks, their mean and their largest distance to that depot
    aggregation       (N, N)  sparse: row i holds 1/count at each of node i's neighbours, so
                              aggregation @ h is the neighbour mean of eq. 21
    task_average      (B, N)  sparse: row b averages instance b's task nodes
    robot_average     (B, N)  sparse: row b averages instance b's robot nodes

The sparse matrices come in two layouts: CSR, ~10x faster than gathering (N, k, d) for a
forward pass, and COO, whose backward pass is the one torch computes correctly (CSR's
gradient with respect to the dense operand is wrong in torch 2.13; a test pins COO's).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from ..core.normalize import NormalizedGraph
from ..core.problem import Problem
from ..heuristics.allocators import angle_keys, default_allocation
from .fleet import FLEET_COLUMNS, TASK_ROBOT_TERMS, node_columns, skill_mask, task_robot_terms

#: Angular bins of the coarse polar level (``polar_context``).
POLAR_BINS = 16
POLAR_FEATURES = 4

#: Distances between canonical points (map diameter 1) are compared on this grid when picking
#: neighbours.
NEIGHBOUR_RESOLUTION = 1e-9
#: Candidates beyond k whose ties are resolved exactly (a ring of a square grid holds 8).
TIE_CANDIDATES = 8

# Rows of the distance matrix handled at once when finding neighbours, so a 5000-task
# request needs ~20 MB instead of ~100 MB.
_KNN_CHUNK = 1024


@dataclass
class SparsePair:
    """One sparse matrix in both layouts; ``matmul`` picks the one fit for the pass."""

    csr: torch.Tensor
    coo: torch.Tensor

    @classmethod
    def of(cls, rows: torch.Tensor, cols: torch.Tensor, values: torch.Tensor, shape) -> SparsePair:
        coo = torch.sparse_coo_tensor(
            torch.stack([rows, cols]), values, shape, check_invariants=False
        ).coalesce()
        with warnings.catch_warnings():  # "CSR support is in beta": matmul is all we use
            warnings.simplefilter("ignore", UserWarning)
            return cls(coo.to_sparse_csr(), coo)

    def matmul(self, dense: torch.Tensor) -> torch.Tensor:
        if torch.is_grad_enabled() and dense.requires_grad:
            return torch.sparse.mm(self.coo, dense)
        return self.csr @ dense


def _averaging(groups: torch.Tensor, members: torch.Tensor, count: int, size: int) -> SparsePair:
    """(count, size): row g averages the nodes ``members`` whose group is ``groups``."""
    ones = torch.ones(len(members), dtype=torch.float32)
    per_group = torch.zeros(count).index_add_(0, groups, ones).clamp(min=1.0)
    return SparsePair.of(groups, members, 1.0 / per_group[groups], (count, size))


@dataclass
class GraphBatch:
    features: torch.Tensor
    neighbours: torch.Tensor
    neighbour_weight: torch.Tensor
    node_graph: torch.Tensor
    is_task: torch.Tensor
    task_nodes: torch.Tensor
    task_graph: torch.Tensor
    robot_nodes: torch.Tensor
    robot_mask: torch.Tensor
    task_robot_distance: torch.Tensor
    task_polar: torch.Tensor
    task_robot_terms: torch.Tensor
    task_allowed: torch.Tensor
    num_tasks: list[int]
    num_robots: list[int]
    aggregation: SparsePair
    task_average: SparsePair
    robot_average: SparsePair
    graphs: Sequence[NormalizedGraph] = ()
    _start: torch.Tensor | None = None

    @property
    def one_depot_each(self) -> bool:
        """Every instance's robots all stand at one depot (the sweep's case)."""
        for graph in self.graphs:
            places = np.asarray(graph.features[graph.num_tasks :, 1:])
            if len(places) and not (places == places[0]).all():
                return False
        return True

    @property
    def num_graphs(self) -> int:
        return len(self.num_tasks)

    def start_allocation(self) -> torch.Tensor:
        """(T,) the sweep / nearest-depot allocation of every instance, computed on its
        canonical coordinates (so it inherits the frame's invariance); built on first use."""
        if self._start is None:
            parts = [default_allocation(canonical_problem(g)) for g in self.graphs]
            self._start = torch.from_numpy(np.concatenate(parts).astype(np.int64))
        return self._start


def canonical_problem(graph: NormalizedGraph) -> Problem:
    """The instance in its canonical frame (robots' depots, tasks), as the network sees it."""
    points = graph.canonical_points
    return Problem(points[graph.num_tasks :], points[: graph.num_tasks])


def _nearest_tasks(points: torch.Tensor, num_tasks: int, k: int) -> tuple[torch.Tensor, int]:
    """For every node, the indices of its ``k`` nearest tasks, excluding itself."""
    num_nodes = points.shape[0]
    k_eff = min(k, num_tasks - 1) if num_tasks > 1 else 0
    if k_eff <= 0:
        return torch.zeros((num_nodes, 0), dtype=torch.long), 0
    tasks = points[:num_tasks]
    chunks = []
    for start in range(0, num_nodes, _KNN_CHUNK):
        block = points[start : start + _KNN_CHUNK]
        distance = torch.cdist(block, tasks)
        rows = torch.arange(start, start + block.shape[0])
        is_self = rows < num_tasks
        distance[is_self.nonzero().squeeze(1), rows[is_self]] = float("inf")
        # Ties (a grid's equal spacings) go to the lower index, decided on exact integer keys
        # (distance on a NEIGHBOUR_RESOLUTION grid, then index) among a few more candidates
        # than needed: float noise would otherwise pick different neighbours for two copies
        # of a symmetric layout.
        wide = min(k_eff + TIE_CANDIDATES, num_tasks)
        # argpartition: the wide smallest in any order, ~2.5x faster than topk at this k
        candidates = torch.from_numpy(
            np.argpartition(distance.numpy(), wide - 1, axis=1)[:, :wide].astype(np.int64)
        )
        exact = (block.double()[:, None, :] - tasks.double()[candidates]).norm(dim=-1)
        steps = torch.round(exact / NEIGHBOUR_RESOLUTION).to(torch.int64)
        steps[is_self.nonzero().squeeze(1)] = torch.where(
            candidates[is_self] == rows[is_self, None],
            torch.iinfo(torch.int64).max // (2 * num_tasks),
            steps[is_self],
        )
        key = steps * num_tasks + candidates
        picked = torch.topk(key, k_eff, dim=1, largest=False, sorted=True).indices
        chunks.append(torch.gather(candidates, 1, picked))
    return torch.cat(chunks), k_eff


def polar_context(tasks: np.ndarray, depots: np.ndarray) -> np.ndarray:
    """(n, POLAR_FEATURES) per task: distance r to its nearest depot, and for the tasks of
    that depot in the same angular bin (bins smoothed 1/4, 1/2, 1/4 with the next ones): their
    share of the tasks (x POLAR_BINS, 1 = even), mean r and largest r. A sector's tour depends
    on how far the map reaches in its direction, which at n = 1000 lies far beyond what three
    hops over 10 nearest tasks see; this coarse level sees it at every n."""
    n = len(tasks)
    if n == 0:
        return np.zeros((0, POLAR_FEATURES), dtype=np.float32)
    delta = tasks[:, None, :] - depots[None, :, :]
    distance = np.hypot(delta[..., 0], delta[..., 1])
    nearest = distance.argmin(axis=1)
    radius = distance[np.arange(n), nearest]
    # Bins from the exact angle keys of the sweep (integer arithmetic), so that a task on a
    # bin edge falls on the same side in every copy of a symmetric map.
    bins = np.zeros(n, dtype=np.int64)
    for depot in range(len(depots)):
        mine = nearest == depot
        if mine.any():
            keys, turn = angle_keys(depots[depot], tasks[mine])
            bins[mine] = keys * POLAR_BINS // turn
    key = nearest * POLAR_BINS + bins
    slots = len(depots) * POLAR_BINS
    count = np.bincount(key, minlength=slots).astype(np.float64).reshape(-1, POLAR_BINS)
    total = np.bincount(key, weights=radius, minlength=slots).reshape(-1, POLAR_BINS)
    reach = np.zeros(slots)
    np.maximum.at(reach, key, radius)
    largest = reach.reshape(-1, POLAR_BINS)

    def smooth(values: np.ndarray) -> np.ndarray:
        return 0.5 * values + 0.25 * (np.roll(values, 1, axis=1) + np.roll(values, -1, axis=1))

    count_s, total_s = smooth(count), smooth(total)
    mean = total_s / np.maximum(count_s, 1e-9)
    share = count_s * POLAR_BINS / n
    largest_s = np.maximum(
        largest, np.maximum(np.roll(largest, 1, axis=1), np.roll(largest, -1, axis=1))
    )
    d, b = nearest, bins
    return np.stack([radius, share[d, b], mean[d, b], largest_s[d, b]], axis=1).astype(np.float32)


def build_batch(
    graphs: Sequence[NormalizedGraph],
    neighbours: int,
    problems: Sequence[Problem] | None = None,
    fleet_inputs: bool = False,
) -> GraphBatch:
    """One disjoint graph of ``graphs``. ``fleet_inputs``: the nodes carry the fleet columns
    of ``problems`` (the problems the graphs were normalized from; without them, the paper's
    problem: zeros), and the skill mask and leg terms are filled in."""
    if problems is not None and len(problems) != len(graphs):
        raise ValueError("one problem per graph")
    feature_blocks, neighbour_blocks, weight_blocks, graph_ids = [], [], [], []
    is_task_blocks, task_nodes, task_graph, distance_blocks = [], [], [], []
    polar_blocks, term_blocks, allowed_blocks = [], [], []
    max_robots = max(g.num_robots for g in graphs)
    robot_nodes = torch.zeros((len(graphs), max_robots), dtype=torch.long)
    robot_mask = torch.zeros((len(graphs), max_robots), dtype=torch.bool)
    offset = 0
    for b, graph in enumerate(graphs):
        n, m = graph.num_tasks, graph.num_robots
        features = torch.from_numpy(np.array(graph.features, dtype=np.float32))
        points = features[:, 1:3]
        terms = torch.zeros((n, max_robots, TASK_ROBOT_TERMS), dtype=torch.float32)
        allowed = torch.ones((n, max_robots), dtype=torch.bool)
        if fleet_inputs:
            problem = problems[b] if problems is not None else None
            columns = np.zeros((n + m, FLEET_COLUMNS), dtype=np.float32)
            if problem is not None:
                columns = node_columns(problem, graph)
                terms[:, :m] = torch.from_numpy(task_robot_terms(problem, graph))
                allowed[:, :m] = torch.from_numpy(skill_mask(problem))
            features = torch.cat([features, torch.from_numpy(columns)], dim=1)
        elif problems is not None:
            allowed[:, :m] = torch.from_numpy(skill_mask(problems[b]))
        term_blocks.append(terms)
        allowed_blocks.append(allowed)
        nearest, k_eff = _nearest_tasks(points, n, neighbours)
        padded = torch.zeros((n + m, neighbours), dtype=torch.long)
        weight = torch.zeros((n + m, neighbours), dtype=torch.float32)
        if k_eff > 0:
            padded[:, :k_eff] = nearest + offset
            weight[:, :k_eff] = 1.0 / k_eff
        padded[:, k_eff:] = torch.arange(offset, offset + n + m)[:, None]  # harmless, weight 0
        feature_blocks.append(features)
        neighbour_blocks.append(padded)
        weight_blocks.append(weight)
        graph_ids.append(torch.full((n + m,), b, dtype=torch.long))
        is_task_blocks.append(torch.arange(n + m) < n)
        task_nodes.append(torch.arange(offset, offset + n))
        task_graph.append(torch.full((n,), b, dtype=torch.long))
        robot_nodes[b, :m] = torch.arange(offset + n, offset + n + m)
        robot_mask[b, :m] = True
        distance = torch.zeros((n, max_robots), dtype=torch.float32)
        distance[:, :m] = torch.cdist(points[:n], points[n:]) if n else distance[:, :m]
        distance_blocks.append(distance)
        canonical = np.asarray(graph.features[:, 1:3], dtype=np.float64)
        polar_blocks.append(torch.from_numpy(polar_context(canonical[:n], canonical[n:])))
        offset += n + m
    neighbours_all = torch.cat(neighbour_blocks)
    weights_all = torch.cat(weight_blocks)
    node_graph = torch.cat(graph_ids)
    is_task = torch.cat(is_task_blocks)
    real = weights_all.reshape(-1) > 0
    rows = torch.arange(offset).repeat_interleave(neighbours)[real]
    aggregation = SparsePair.of(
        rows, neighbours_all.reshape(-1)[real], weights_all.reshape(-1)[real], (offset, offset)
    )
    nodes = torch.arange(offset)
    count = len(graphs)
    task_average = _averaging(node_graph[is_task], nodes[is_task], count, offset)
    robot_average = _averaging(node_graph[~is_task], nodes[~is_task], count, offset)
    return GraphBatch(
        features=torch.cat(feature_blocks),
        neighbours=neighbours_all,
        neighbour_weight=weights_all,
        node_graph=node_graph,
        is_task=is_task,
        task_nodes=torch.cat(task_nodes),
        task_graph=torch.cat(task_graph),
        robot_nodes=robot_nodes,
        robot_mask=robot_mask,
        task_robot_distance=torch.cat(distance_blocks),
        task_polar=torch.cat(polar_blocks),
        task_robot_terms=torch.cat(term_blocks),
        task_allowed=torch.cat(allowed_blocks),
        num_tasks=[g.num_tasks for g in graphs],
        num_robots=[g.num_robots for g in graphs],
        aggregation=aggregation,
        task_average=task_average,
        robot_average=robot_average,
        graphs=list(graphs),
    )
