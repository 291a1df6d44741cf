"""REINFORCE's exploration on the sector head's log-charges.

A sample cuts a shared depot's sectors with perturbed charges. Independent noise per task
(``per_task_noise``) moves a cut only by the noise summed over one sector, which averages out
as sectors grow: at n = 1000 and m = 10 a noise of 0.25 per task shifts a sector's charge by
about 2.5 %, while the cuts the network gets wrong there are about 10 % of a sector off. The
angular noise (``angular_noise``) is smooth along the sweep instead: the first ``modes``
Fourier modes of each task's place in its depot's angular order, with random amplitudes. It
moves whole sectors by the same relative amount at every n, in a space of 2 × ``modes``
dimensions instead of n.

Both are Gaussian, so their score (the gradient of the log-density of the drawn charges with
respect to the network's mean) is closed-form. For the angular noise the density lives on the
span of the basis B: with x = mu + B c, c ~ N(0, s^2 I), the score is B (B^T B)^-1 c / s^2
(the pseudo-inverse of the covariance s^2 B B^T applied to x - mu), so REINFORCE's surrogate is
the inner product of the mean with that direction.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from ..core.normalize import NormalizedGraph
from ..heuristics.allocators import angular_order, depot_groups


@dataclass(frozen=True)
class ChargeSamples:
    """K noisy copies of the log-charges and the REINFORCE surrogate of their log-density."""

    drawn: torch.Tensor  # (K, T) the perturbed log-charges (no gradient)
    surrogate: torch.Tensor  # (K, T) per-task terms whose gradient is the score wrt the mean


def sweep_phases(graph: NormalizedGraph) -> np.ndarray:
    """(T,) each task's place in the angular order around its nearest depot location, as an
    angle in [0, 2 pi): rank / count of that depot's tasks (canonical frame)."""
    points = graph.canonical_points
    tasks = points[: graph.num_tasks]
    locations, _ = depot_groups(points[graph.num_tasks :])
    nearest = np.argmin(
        np.linalg.norm(tasks[:, None, :] - np.asarray(locations)[None, :, :], axis=2), axis=1
    )
    phases = np.zeros(graph.num_tasks)
    for index, place in enumerate(locations):
        mine = np.flatnonzero(nearest == index)
        if len(mine) == 0:
            continue
        order = angular_order(np.asarray(place), tasks[mine])
        phases[mine[order]] = 2.0 * np.pi * np.arange(len(mine)) / len(mine)
    return phases


def angular_basis(phases: np.ndarray, modes: int) -> np.ndarray:
    """(T, 2 modes) cos(k phase), sin(k phase) for k = 1..modes, scaled by 1/sqrt(modes) so
    that a task's noise has about the amplitudes' spread whatever ``modes`` is."""
    k = np.arange(1, modes + 1)
    angles = phases[:, None] * k[None, :]
    return np.concatenate([np.cos(angles), np.sin(angles)], axis=1) / np.sqrt(modes)


def per_task_noise(
    mean: torch.Tensor, count: int, spread: float, generator: torch.Generator
) -> ChargeSamples:
    """Independent lognormal noise per task: log-density -(x - mu)^2 / (2 s^2) per task."""
    noise = torch.randn((count, mean.shape[0]), generator=generator)
    drawn = mean.detach()[None, :] + spread * noise
    surrogate = -((drawn - mean[None, :]) ** 2) / (2 * spread**2)
    return ChargeSamples(drawn, surrogate)


def angular_noise(
    mean: torch.Tensor,
    graphs: Sequence[NormalizedGraph],
    count: int,
    spread: float,
    modes: int,
    generator: torch.Generator,
) -> ChargeSamples:
    """Smooth noise along each instance's sweep (module docstring), instance by instance."""
    drawn_blocks, surrogate_blocks, start = [], [], 0
    for graph in graphs:
        block = mean[start : start + graph.num_tasks]
        start += graph.num_tasks
        basis = torch.from_numpy(angular_basis(sweep_phases(graph), modes)).to(mean.dtype)
        amplitudes = spread * torch.randn((2 * modes, count), generator=generator, dtype=mean.dtype)
        drawn_blocks.append(block.detach()[None, :] + (basis @ amplitudes).T)
        # B (B^T B)^-1 c / s^2; lstsq keeps it defined when few tasks make B rank-deficient
        gram = basis.T @ basis
        direction = basis @ torch.linalg.lstsq(gram, amplitudes).solution / spread**2
        surrogate_blocks.append(block[None, :] * direction.T.detach())
    return ChargeSamples(torch.cat(drawn_blocks, dim=1), torch.cat(surrogate_blocks, dim=1))
