"""From the network's outputs to allocations: greedy argmax or K seeded samples, and the
sector decoder of a network with a sector head."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from ..core.normalize import NormalizedGraph
from ..heuristics.allocators import angular_order, charged_sectors, depot_groups

#: Log-charges are rounded to this grid before cutting, so that tasks a symmetric layout makes
#: equivalent get equal charges although the forward pass rounds them differently (float32).
LOG_CHARGE_RESOLUTION = 1e-3

#: Spread (standard deviation of the log) of the noise a sample puts on the charges, so that
#: sampled allocations of a shared depot differ in where their sectors are cut.
SAMPLE_CHARGE_NOISE = 0.25


def greedy(log_probs: torch.Tensor) -> torch.Tensor:
    """(T,) the most probable robot of every task (deterministic; ties to the lower index)."""
    return log_probs.argmax(dim=1)


def sample(log_probs: torch.Tensor, count: int, generator: torch.Generator) -> torch.Tensor:
    """(count, T) independent allocations drawn from p(task -> robot), all in one call."""
    if log_probs.shape[0] == 0:
        return torch.zeros((count, 0), dtype=torch.long)
    return torch.multinomial(log_probs.exp(), count, replacement=True, generator=generator).T


def shared_depots(graph: NormalizedGraph) -> list[tuple[np.ndarray, np.ndarray]]:
    """(canonical depot, robots) of every depot that two or more robots share."""
    locations, members = depot_groups(graph.canonical_points[graph.num_tasks :])
    return [(place, robots) for place, robots in zip(locations, members) if len(robots) >= 2]


def sweep_order(graph: NormalizedGraph) -> np.ndarray:
    """The tasks in the sweep's angular order around the (first) depot, canonical frame: the
    order in which ``sector_allocation`` cuts a single depot's tasks."""
    points = graph.canonical_points
    return angular_order(points[graph.num_tasks], points[: graph.num_tasks])


def sector_allocation(
    allocation: np.ndarray, log_charge: np.ndarray, graph: NormalizedGraph
) -> np.ndarray:
    """``allocation`` with each shared depot's tasks (those it gives to that depot's robots)
    re-cut into angular sectors of equal total charge, one per robot, in the canonical frame
    (so the result keeps the frame's invariance)."""
    result = np.asarray(allocation, dtype=np.int64).copy()
    points = graph.canonical_points[: graph.num_tasks]
    grid = LOG_CHARGE_RESOLUTION
    charge = np.exp(np.round(np.asarray(log_charge, dtype=np.float64) / grid) * grid)
    for depot, robots in shared_depots(graph):
        mine = np.flatnonzero(np.isin(result, robots))
        if len(mine) == 0:
            continue
        sectors = charged_sectors(depot, points[mine], len(robots), charge[mine])
        result[mine] = robots[sectors]
    return result


def decode_greedy(
    log_probs: torch.Tensor, log_charge: torch.Tensor | None, graphs: Sequence[NormalizedGraph]
) -> list[np.ndarray]:
    """The deterministic allocation of every instance of a batch: argmax, then (with a sector
    head) charged sectors at each shared depot."""
    choice = greedy(log_probs).numpy()
    charges = None if log_charge is None else log_charge.detach().numpy()
    result, start = [], 0
    for graph in graphs:
        block = slice(start, start + graph.num_tasks)
        start += graph.num_tasks
        allocation = choice[block]
        if charges is not None:
            allocation = sector_allocation(allocation, charges[block], graph)
        result.append(allocation)
    return result


def noisy_log_charge(
    log_charge: np.ndarray, count: int, rng: np.random.Generator
) -> list[np.ndarray]:
    """``count`` perturbed copies of the log-charges (lognormal noise, SAMPLE_CHARGE_NOISE)."""
    return [
        log_charge + rng.normal(0.0, SAMPLE_CHARGE_NOISE, len(log_charge)) for _ in range(count)
    ]
