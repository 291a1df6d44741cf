"""What one search run returns: the solution and the run's own statistics.

Returned per call rather than kept on the refiner, so concurrent solves sharing one refiner
never read each other's numbers.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from ..core.solution import Solution


@dataclass
class SearchStats:
    iterations: int = 0  # ruin-and-recreate iterations
    improvements: int = 0  # new best solutions found by them
    lkh_calls: int = 0
    lkh_seconds: float = 0.0
    routing_failures: int = 0  # tour-solver calls that failed; their routes were kept
    start_value: float = 0.0  # objective of the best start
    final_value: float = 0.0  # objective of the answer
    helpers: int = 0  # answers of helper searches on idle cores that came back in time
    helper_won: bool = False  # the answer is a helper's
    seconds: float = 0.0  # the search's own wall time (the starts' descents included)

    @property
    def seconds_per_iteration(self) -> float | None:
        """Mean wall time of one ruin-and-recreate iteration (None before the first)."""
        return self.seconds / self.iterations if self.iterations else None

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class SearchResult:
    solution: Solution
    stats: SearchStats = field(default_factory=SearchStats)
