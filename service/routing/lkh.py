"""LKH (Lin-Kernighan-Helsgaun) through elkai: the only module that imports elkai.

Why the extra care:
* LKH's EUC_2D distances are rounded to integers, so a map in [0, 1] would collapse to a
  handful of distinct distances. Every tour is shifted and scaled to a fixed integer range
  (``COORDINATE_RANGE``) before solving, so metres, kilometres and unit squares give the same
  tour.
* The C library keeps global state and is not re-entrant: every call goes through one lock.
  Crash isolation (a segfault must not take the service down) is the job of
  ``routing.isolated``, which runs this solver in a child process.
* LKH is randomized: a fixed SEED makes it deterministic.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import elkai._elkai as _native
import numpy as np

from ..core.errors import InvalidParameterError, RoutingError
from .protocol import closed_form_order

# Large enough that rounding to integers loses nothing that matters (relative error ~1e-6),
# small enough that LKH's integer costs (times its PRECISION of 100) never overflow.
COORDINATE_RANGE = 1_000_000.0

_native_lock = threading.Lock()


@dataclass(frozen=True)
class LKHSolver:
    """Exact enough TSP for one robot; ``runs`` and ``max_trials`` trade time for quality."""

    runs: int = 1
    max_trials: int | None = None  # None: LKH's default (the number of nodes)
    seed: int = 12345
    name: str = "lkh"

    def __post_init__(self) -> None:
        if self.runs < 1 or (self.max_trials is not None and self.max_trials < 1):
            raise InvalidParameterError("runs and max_trials must be positive")

    def _parameters(self) -> str:
        lines = [f"RUNS = {self.runs}", f"SEED = {self.seed}", "PROBLEM_FILE = :stdin:"]
        if self.max_trials is not None:
            lines.insert(1, f"MAX_TRIALS = {self.max_trials}")
        return "\n".join(lines) + "\n"

    def order_many(self, tours) -> list[np.ndarray]:
        return [self.order(depot, stops) for depot, stops in tours]

    def order(self, depot: np.ndarray, stops: np.ndarray) -> np.ndarray:
        tiny = closed_form_order(depot, stops)
        if tiny is not None:
            return tiny
        nodes = np.concatenate([np.asarray(depot, dtype=np.float64)[None], stops])
        low = nodes.min(axis=0)
        extent = float((nodes.max(axis=0) - low).max())
        if extent == 0.0:  # all stops on the depot: every order is optimal (length 0)
            return np.arange(len(stops))
        scaled = (nodes - low) * (COORDINATE_RANGE / extent)
        problem = (
            f"TYPE : TSP\nDIMENSION : {len(nodes)}\nEDGE_WEIGHT_TYPE : EUC_2D\nNODE_COORD_SECTION\n"
            + "".join(f"{i + 1} {x:.2f} {y:.2f}\n" for i, (x, y) in enumerate(scaled))
        )
        with _native_lock:
            tour = _native.solve_problem(self._parameters(), problem)
        tour = np.asarray(tour, dtype=np.int64) - 1
        if len(tour) != len(nodes) or set(tour.tolist()) != set(range(len(nodes))):
            raise RoutingError(f"LKH returned a malformed tour of {len(tour)} nodes")
        start = int(np.flatnonzero(tour == 0)[0])
        rotated = np.roll(tour, -start)[1:] - 1  # drop the depot, back to stop indices
        return rotated
