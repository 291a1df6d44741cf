"""A running search's window to its caller: progress reports out, a stop request in.

The search calls ``SearchWatch.report`` at most every ``REPORT_INTERVAL_S`` and on every new
best, and asks ``stop_requested`` as often; a stop ends the run at once with the best plan
found so far (the caller gets a complete, valid answer). Without a watch nothing changes.
``SearchControl`` is the thread-safe implementation a long-running job hands in: the solve
thread reports, another thread reads the latest report and may ask for a stop.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Protocol

#: The search reports at most this often (and on every new best).
REPORT_INTERVAL_S = 0.2


@dataclass(frozen=True)
class SearchProgress:
    elapsed_s: float  # since the search began
    best_objective: float  # eq. 10 on the durations of the best plan so far
    best_makespan: float  # its longest route duration
    improvements: int  # new bests found by ruin-and-recreate so far
    iterations: int


class SearchWatch(Protocol):
    def report(self, progress: SearchProgress) -> None: ...

    def stop_requested(self) -> bool: ...


class SearchControl:
    """A ``SearchWatch`` shared between the solving thread and a monitoring thread."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._latest: SearchProgress | None = None
        self._stop = threading.Event()

    def report(self, progress: SearchProgress) -> None:
        with self._lock:
            self._latest = progress

    @property
    def latest(self) -> SearchProgress | None:
        with self._lock:
            return self._latest

    def request_stop(self) -> None:
        self._stop.set()

    def stop_requested(self) -> bool:
        return self._stop.is_set()
