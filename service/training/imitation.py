"""Imitation that respects the symmetry of robots sharing a depot.

Two robots at the same depot can swap their task sets without changing the solution, so a
teacher's robot labels are arbitrary within each shared depot. Scoring the prediction against
them as given would ask the network to guess the teacher's numbering. Instead, per instance and
per shared depot, the teacher's robots are matched to the predicted robots by the assignment
that maximizes the prediction's log-likelihood of the teacher's partition (Hungarian method,
``core.assignment``), and the cross-entropy is taken against the matched labels. Robots with
a depot of their own match only themselves.
"""

from __future__ import annotations

import numpy as np
import torch

from ..core.assignment import linear_assignment
from ..heuristics.allocators import depot_groups as heuristic_depot_groups
from ..policy.features import GraphBatch


def depot_groups(batch: GraphBatch, instance: int) -> list[np.ndarray]:
    """Robots (0-based, of ``instance``) grouped by depot; canonical coordinates of robots at
    one depot are computed identically, so equality is exact."""
    graph = batch.graphs[instance]
    return heuristic_depot_groups(graph.canonical_points[graph.num_tasks :])[1]


def matched_labels(log_probs: torch.Tensor, labels: np.ndarray, batch: GraphBatch) -> np.ndarray:
    """The teacher's ``labels`` (one per task of the batch's first instances, as many as there
    are labels), with each shared depot's robots renamed to the predicted robots that best
    explain them under ``log_probs`` (T, M)."""
    scores = log_probs.detach().numpy()
    matched = np.asarray(labels, dtype=np.int64).copy()
    start = 0
    for b, n in enumerate(batch.num_tasks):
        if start >= len(matched):
            break
        block = slice(start, start + n)
        start += n
        for robots in depot_groups(batch, b):
            if len(robots) < 2:
                continue
            members = np.isin(matched[block], robots)
            if not members.any():
                continue
            teacher = matched[block][members]
            one_hot = (teacher[:, None] == robots[None, :]).astype(np.float64)  # (t, g)
            likelihood = scores[block][members][:, robots].astype(np.float64)  # (t, g)
            # cost[k, j]: minus the log-likelihood of giving teacher robot k's tasks to j
            cost = -(one_hot.T @ likelihood)
            to_predicted = robots[linear_assignment(cost)]
            lookup = dict(zip(robots.tolist(), to_predicted.tolist()))
            renamed = matched[block].copy()
            renamed[members] = [lookup[int(r)] for r in teacher]
            matched[block] = renamed
    return matched


def matched_loss(
    rounds: list[torch.Tensor], labels: np.ndarray, batch: GraphBatch
) -> tuple[torch.Tensor, list[float]]:
    """Mean over decoding rounds of the cross-entropy against labels matched to that round's
    prediction; and each round's accuracy against its matched labels."""
    losses, accuracies = [], []
    for log_probs in rounds:
        log_probs = log_probs[: len(labels)]  # the labelled instances come first
        target = torch.from_numpy(matched_labels(log_probs, labels, batch))
        losses.append(torch.nn.functional.nll_loss(log_probs, target))
        accuracies.append(float((log_probs.detach().argmax(dim=1) == target).float().mean()))
    return torch.stack(losses).mean(), accuracies


def centred_log(values: np.ndarray, sizes: list[int]) -> np.ndarray:
    """log(values) minus each instance's mean (instances of ``sizes`` tasks, in order)."""
    logs = np.log(np.asarray(values, dtype=np.float64))
    parts, start = [], 0
    for size in sizes:
        block = logs[start : start + size]
        parts.append(block - block.mean() if size else block)
        start += size
    return np.concatenate(parts) if parts else logs


def charge_loss(
    log_charge: torch.Tensor,
    target: np.ndarray,
    first_task: int,
    orders: list[np.ndarray],
    robots: list[int],
) -> tuple[torch.Tensor, float]:
    """The sector head's loss on the instances whose tasks start at ``first_task``: the mean
    squared error of the centred log-charges against the target's. And, as a readout, how far
    the predicted sector cuts fall from the target's: along each instance's angular order
    (``orders``; ``robots``: its fleet size) the mean absolute difference of the two cumulated
    charge distributions, in sectors (x m); only the cumulated charge decides where a sector
    ends. (Training on that difference directly was tried and cut worse at n >= 200:
    docs/training-notes.md.)"""
    predicted = log_charge[first_task:]
    wanted = torch.from_numpy(np.asarray(target)).to(predicted.dtype)
    loss = ((predicted - wanted) ** 2).mean()
    errors, start = [], 0
    values = predicted.detach().double()
    for order, m in zip(orders, robots):
        n = len(order)
        index = torch.from_numpy(order)
        mine = torch.softmax(values[start : start + n][index], dim=0)
        theirs = torch.softmax(wanted.double()[start : start + n][index], dim=0)
        errors.append(float(((torch.cumsum(mine, 0) - torch.cumsum(theirs, 0)) * m).abs().mean()))
        start += n
    return loss, float(np.mean(errors)) if errors else 0.0


def same_depot(batch: GraphBatch) -> torch.Tensor:
    """(B, M, M): robots j and k of an instance stand at the same depot (padding: neither)."""
    places = batch.features[batch.robot_nodes, 1:3]  # (B, M, 2)
    equal = (places[:, :, None, :] == places[:, None, :, :]).all(dim=-1)
    real = batch.robot_mask[:, :, None] & batch.robot_mask[:, None, :]
    return equal & real


def depot_log_probs(
    log_probs: torch.Tensor, choices: torch.Tensor, batch: GraphBatch
) -> torch.Tensor:
    """(T, K) log-probability of each sampled robot's *depot*: the sum of p over the robots
    standing there (log-sum-exp), which is the action a sector decoder keeps."""
    together = same_depot(batch)[batch.task_graph[:, None], choices.T]  # (T, K, M)
    spread = log_probs[:, None, :].expand(-1, choices.shape[0], -1)
    return torch.logsumexp(spread.masked_fill(~together, float("-inf")), dim=-1)
