"""From per-task robot probabilities to allocations: greedy argmax or K seeded samples."""

from __future__ import annotations

import torch


def greedy(log_probs: torch.Tensor) -> torch.Tensor:
    """(T,) the most probable robot of every task (deterministic; ties to the lower index)."""
    return log_probs.argmax(dim=1)


def sample(log_probs: torch.Tensor, count: int, generator: torch.Generator) -> torch.Tensor:
    """(count, T) independent allocations drawn from p(task -> robot), all in one call."""
    if log_probs.shape[0] == 0:
        return torch.zeros((count, 0), dtype=torch.long)
    return torch.multinomial(log_probs.exp(), count, replacement=True, generator=generator).T
