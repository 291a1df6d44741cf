"""The frame a tour solver works in: arrays of the right shape, rescaled into the unit box."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def as_tour_arrays(depot: ArrayLike, stops: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """The depot as ``(2,)`` and the stops as ``(k, 2)`` float arrays."""
    return (
        np.asarray(depot, dtype=np.float64),
        np.asarray(stops, dtype=np.float64).reshape(-1, 2),
    )


def unit_frame(depot: np.ndarray, stops: np.ndarray) -> np.ndarray | None:
    """Depot then stops, shifted and scaled into the unit box; None when all coincide.

    The same frame for every unit, so metres, kilometres and the unit square give the same
    tour. Dividing by the extent (rather than multiplying by its inverse) keeps subnormal
    extents finite.
    """
    nodes = np.concatenate([depot[None], stops])
    low = nodes.min(axis=0)
    extent = float((nodes.max(axis=0) - low).max())
    if extent == 0.0:
        return None
    return (nodes - low) / extent
