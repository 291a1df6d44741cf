"""Curriculum for imitation: which instance sizes a step may draw, and how many at once.

Stages open larger instances as training goes on (``(first_step, largest_n)``, in step
order), so the network first learns small maps, where a step is cheap and the teacher is
near optimal, then sees the sizes where the one-shot decoder broke down. A batch is filled
up to a budget of tasks rather than a count of instances, so a step at n = 1000 costs about
what a step at n = 50 does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InvalidParameterError


@dataclass(frozen=True)
class Curriculum:
    stages: tuple[tuple[int, int], ...]
    task_budget: int
    max_instances: int = 64

    def __post_init__(self) -> None:
        if not self.stages:
            raise InvalidParameterError("a curriculum needs at least one stage")
        steps = [int(step) for step, _ in self.stages]
        if steps[0] != 0 or steps != sorted(set(steps)):
            raise InvalidParameterError("stages must start at step 0, in increasing step order")
        if any(int(n) < 1 for _, n in self.stages):
            raise InvalidParameterError("each stage's largest n must be >= 1")
        if self.task_budget < 1 or self.max_instances < 1:
            raise InvalidParameterError("task_budget and max_instances must be >= 1")

    def largest_n(self, step: int) -> int:
        """The largest instance a batch of ``step`` may hold."""
        largest = self.stages[0][1]
        for first, n in self.stages:
            if step >= first:
                largest = n
        return int(largest)

    def draw(self, rng: np.random.Generator, sizes: np.ndarray, step: int) -> np.ndarray:
        """Indices of items (``sizes`` = their task counts) for one batch: items within the
        stage's size, in random order, until ``task_budget`` tasks or ``max_instances``.
        At least one item; the smallest one when none fits the stage."""
        sizes = np.asarray(sizes)
        eligible = np.flatnonzero(sizes <= self.largest_n(step))
        if len(eligible) == 0:
            return np.array([int(np.argmin(sizes))])
        order = rng.permutation(eligible)
        totals = np.cumsum(sizes[order])
        count = int(np.searchsorted(totals, self.task_budget, side="left")) + 1
        return order[: max(1, min(count, self.max_instances, len(order)))]
