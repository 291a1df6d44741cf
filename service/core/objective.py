"""The objectives of the paper: minmax (eq. 1), minavg (eq. 2), weighted sum (eq. 10-11)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InvalidParameterError

#: The paper's suggestion (omega_1 >> omega_2): makespan first, total energy a little.
DEFAULT_MAKESPAN_WEIGHT = 0.9


def makespan(lengths: np.ndarray) -> float:
    """Eq. 1: the longest tour (the completion time when robots move at equal speed)."""
    return float(np.max(lengths)) if len(lengths) else 0.0


def mean_length(lengths: np.ndarray) -> float:
    """Eq. 2: the total length divided by the number of robots."""
    return float(np.mean(lengths)) if len(lengths) else 0.0


@dataclass(frozen=True)
class Objective:
    """Eq. 10: ``w * max(L) + (1 - w) * mean(L)`` with ``w = makespan_weight`` in ``[0, 1]``."""

    makespan_weight: float = DEFAULT_MAKESPAN_WEIGHT

    def __post_init__(self) -> None:
        w = self.makespan_weight
        if not (isinstance(w, (int, float)) and np.isfinite(w) and 0.0 <= w <= 1.0):
            raise InvalidParameterError(f"makespan_weight must lie in [0, 1], got {w!r}")

    def __call__(self, lengths: np.ndarray) -> float:
        w = self.makespan_weight
        return w * makespan(lengths) + (1.0 - w) * mean_length(lengths)

    def batch(self, lengths: np.ndarray) -> np.ndarray:
        """Objective of each row of a ``(batch, m)`` array of tour lengths."""
        w = self.makespan_weight
        return np.asarray(w * lengths.max(axis=-1) + (1.0 - w) * lengths.mean(axis=-1))
