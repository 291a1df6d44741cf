"""Fault injection for tests: a tour solver that crashes or hangs on a chosen input.

Not used by the service. It lives in the package (not in ``tests/``) because
``IsolatedTourSolver`` builds its inner solver in a spawned child, which must be able to import
the factory, and because the API's tests inject the same faults through HTTP.

The trigger is a depot at exactly ``trigger`` (a valid coordinate, so a request can reach it
through every validation layer); every other tour is solved by the wrapped ``LKHSolver``.
"""

from __future__ import annotations

import ctypes
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .lkh import LKHSolver

#: Ways to fail: a segmentation fault, an abort (SIGABRT, as a failed C assert does), a hang.
FAULT_MODES = ("segfault", "abort", "hang")
#: The default trigger: a depot there makes the solver fail.
DEFAULT_TRIGGER = (-7_777.0, 7_777.0)


@dataclass(frozen=True)
class FaultyTourSolver:
    """``LKHSolver`` that fails in ``mode`` when a tour's depot equals ``trigger``."""

    mode: str = "segfault"
    trigger: tuple[float, float] = DEFAULT_TRIGGER
    hang_s: float = 3600.0
    inner: LKHSolver = field(default_factory=LKHSolver)
    name: str = "faulty-lkh"

    def __post_init__(self) -> None:
        if self.mode not in FAULT_MODES:
            raise ValueError(f"mode must be one of {FAULT_MODES}, got {self.mode!r}")

    def _fail(self) -> None:
        if self.mode == "segfault":
            ctypes.string_at(0)  # reads address 0: SIGSEGV, exactly like a native bug
        elif self.mode == "abort":
            os.abort()
        else:
            time.sleep(self.hang_s)

    def order_many(self, tours) -> list[np.ndarray]:
        return [self.order(depot, stops) for depot, stops in tours]

    def order(self, depot: np.ndarray, stops: np.ndarray) -> np.ndarray:
        if tuple(np.asarray(depot, dtype=np.float64).tolist()) == tuple(self.trigger):
            self._fail()
        return self.inner.order(depot, stops)

    def order_many_matrices(self, blocks: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Cost blocks carry no depot coordinate to trigger on: a block whose depot row costs
        ``abs(trigger[0])`` to every stop fails (built on purpose), the others go to LKH."""
        for block in blocks:
            if len(block) > 1 and np.all(np.asarray(block)[0, 1:] == abs(self.trigger[0])):
                self._fail()
        return self.inner.order_many_matrices(blocks)
