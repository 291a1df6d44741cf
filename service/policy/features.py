"""Packs normalized graphs (core.normalize, eq. 19) into one disjoint graph for the network.

Several instances of different sizes go through the network in one forward pass: their
nodes are concatenated, neighbour indices point into the concatenation, and per-instance
context (means) and decoder keys are gathered through index tensors.

Shapes (B instances, N nodes in all, T = tasks in all, M = largest fleet, k = neighbours):
    features          (N, 3)  [token, x~, y~]
    neighbours        (N, k)  node indices of each node's k nearest *tasks* (self excluded)
    neighbour_weight  (N, k)  1/count for real neighbours, 0 for padding (mean aggregation)
    node_graph        (N,)    instance of each node
    is_task           (N,)    True for task nodes
    task_nodes        (T,)    node index of each task, instance by instance, in task order
    robot_nodes       (B, M)  node index of each robot (padding points at node 0)
    robot_mask        (B, M)  True for real robots
    task_robot_distance (T, M) canonical distance from each task to each robot's depot
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from ..core.normalize import NormalizedGraph

# Rows of the distance matrix handled at once when finding neighbours, so a 5000-task
# request needs ~20 MB instead of ~100 MB.
_KNN_CHUNK = 1024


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
    num_tasks: list[int]
    num_robots: list[int]

    @property
    def num_graphs(self) -> int:
        return len(self.num_tasks)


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
        chunks.append(torch.topk(distance, k_eff, dim=1, largest=False).indices)
    return torch.cat(chunks), k_eff


def build_batch(graphs: Sequence[NormalizedGraph], neighbours: int) -> GraphBatch:
    feature_blocks, neighbour_blocks, weight_blocks, graph_ids = [], [], [], []
    is_task_blocks, task_nodes, task_graph, distance_blocks = [], [], [], []
    max_robots = max(g.num_robots for g in graphs)
    robot_nodes = torch.zeros((len(graphs), max_robots), dtype=torch.long)
    robot_mask = torch.zeros((len(graphs), max_robots), dtype=torch.bool)
    offset = 0
    for b, graph in enumerate(graphs):
        n, m = graph.num_tasks, graph.num_robots
        features = torch.from_numpy(np.array(graph.features, dtype=np.float32))
        points = features[:, 1:]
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
        offset += n + m
    return GraphBatch(
        features=torch.cat(feature_blocks),
        neighbours=torch.cat(neighbour_blocks),
        neighbour_weight=torch.cat(weight_blocks),
        node_graph=torch.cat(graph_ids),
        is_task=torch.cat(is_task_blocks),
        task_nodes=torch.cat(task_nodes),
        task_graph=torch.cat(task_graph),
        robot_nodes=robot_nodes,
        robot_mask=robot_mask,
        task_robot_distance=torch.cat(distance_blocks),
        num_tasks=[g.num_tasks for g in graphs],
        num_robots=[g.num_robots for g in graphs],
    )
