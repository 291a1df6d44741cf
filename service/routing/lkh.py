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

Speed. LKH's own defaults are tuned for one large instance, not for thousands of 5-200 stop
tours. Most of its time goes into the subgradient ascent (at least 100 iterations of a minimum
1-tree whatever N is, over 50 ascent candidates per node) and into MAX_TRIALS = N trials. The
defaults below come from ``.venv/bin/python benchmarks/tools/tune_lkh.py`` (the same tours for every
setting): MAX_TRIALS = 5, INITIAL_PERIOD = 10, ASCENT_CANDIDATES = 20 and a greedy initial
tour keep the mean tour length within 0.03 % of LKH's defaults on 10-200 stop tours at 5x
(100 stops) to 8x (200 stops) less CPU time (on 500-stop tours: 0.2 % longer, 16x faster).
MAX_TRIALS = 1 or 3 save another 8-15 % at 100 stops but lose up to 0.08 % at 200 stops;
5 keeps a 4x margin under a 0.1 % budget. SUBGRADIENT = NO is faster still but costs about
0.2 % at 200 stops. Tours of up to ``EXACT_MAX_STOPS`` stops never reach LKH (exact
enumeration is cheaper).

Very long tours (more than ``large_tour_stops``, default 2000) switch to Delaunay candidates
without the subgradient ascent, whose cost grows faster than quadratically: on 5000 uniform
stops 0.9 s instead of 6-10 s, for a tour 0.15 % longer (measured with
``benchmarks/tools/fast_path_caps.py``'s instances), so one robot with the maximum number of
tasks is routed well within the routing timeout.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, replace
from functools import cached_property

import elkai._elkai as _native
import numpy as np

from ..core.errors import InvalidParameterError, RoutingError
from .coincident import group_coincident
from .exact import closed_form_order
from .matrix import explicit_problem, matrix_closed_form_order
from .protocol import OrderEachTour
from .unit_frame import as_tour_arrays, unit_frame

# Large enough that rounding to integers loses nothing that matters (relative error ~1e-6),
# small enough that LKH's integer costs (times its PRECISION of 100) never overflow.
COORDINATE_RANGE = 1_000_000.0

#: LKH's candidate-set types that work on 2-D coordinates ("ALPHA" is LKH's default).
CANDIDATE_SET_TYPES = ("ALPHA", "DELAUNAY", "NEAREST-NEIGHBOR", "POPMUSIC", "QUADRANT")
#: LKH's construction heuristics for the first tour of each trial ("WALK" is LKH's default).
INITIAL_TOUR_ALGORITHMS = ("WALK", "GREEDY", "NEAREST-NEIGHBOR", "BORUVKA", "QUICK-BORUVKA")

_native_lock = threading.Lock()


@dataclass(frozen=True)
class LKHSolver(OrderEachTour):
    """Near-optimal TSP for one robot. ``None`` for a parameter means "LKH's own default".

    The defaults are the tuned ones (module docstring); ``LKHSolver.lkh_defaults()`` is LKH
    as shipped (only RUNS = 1 and a fixed SEED), the reference of the tuning.
    """

    runs: int = 1
    max_trials: int | None = 5  # LKH default: the number of nodes
    initial_period: int | None = 10  # LKH default: max(N / 2, 100) ascent iterations
    subgradient: bool = True  # the ascent that turns alpha-nearness into good candidates
    max_candidates: int | None = None  # LKH default: 5 candidate edges per node
    candidate_set_type: str | None = None  # LKH default: ALPHA
    ascent_candidates: int | None = 20  # LKH default: 50 edges per node kept for the ascent
    initial_tour_algorithm: str | None = "GREEDY"  # LKH default: WALK
    seed: int = 12345
    large_tour_stops: int | None = 2000  # longer tours: Delaunay candidates, no ascent
    # Asymmetric cost blocks (one-way aisles) are solved as LKH's 2N-node symmetric transform,
    # where 5 trials leave ~1.4 % on aisle maps and 20 trials 0.3 % (``tests/routing``).
    atsp_min_trials: int = 20
    name: str = "lkh"

    @classmethod
    def lkh_defaults(cls, seed: int = 12345) -> LKHSolver:
        """LKH's shipped parameters (one run), the quality reference of the tuning."""
        return cls(
            max_trials=None,
            initial_period=None,
            ascent_candidates=None,
            initial_tour_algorithm=None,
            seed=seed,
        )

    def __post_init__(self) -> None:
        counts = (
            "runs",
            "max_trials",
            "initial_period",
            "max_candidates",
            "ascent_candidates",
            "large_tour_stops",
            "atsp_min_trials",
        )
        for field_name in counts:
            value = getattr(self, field_name)
            if value is None and field_name != "runs":
                continue
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise InvalidParameterError(f"{field_name} must be a positive int, got {value!r}")
        if self.candidate_set_type is not None and (
            self.candidate_set_type not in CANDIDATE_SET_TYPES
        ):
            raise InvalidParameterError(
                f"candidate_set_type must be one of {CANDIDATE_SET_TYPES}, "
                f"got {self.candidate_set_type!r}"
            )
        if self.initial_tour_algorithm is not None and (
            self.initial_tour_algorithm not in INITIAL_TOUR_ALGORITHMS
        ):
            raise InvalidParameterError(
                f"initial_tour_algorithm must be one of {INITIAL_TOUR_ALGORITHMS}, "
                f"got {self.initial_tour_algorithm!r}"
            )
        if not isinstance(self.seed, int) or self.seed < 0:
            raise InvalidParameterError(f"seed must be a non-negative int, got {self.seed!r}")

    @cached_property
    def parameters(self) -> str:
        """The LKH parameter file, built once per solver."""
        return self._parameter_file(large=False)

    @cached_property
    def atsp_parameters(self) -> str:
        """The parameter file for asymmetric cost blocks (at least ``atsp_min_trials``)."""
        trials = None if self.max_trials is None else max(self.max_trials, self.atsp_min_trials)
        return replace(self, max_trials=trials)._parameter_file(large=False)

    @cached_property
    def large_tour_parameters(self) -> str:
        """The parameter file for tours longer than ``large_tour_stops``."""
        return self._parameter_file(large=True)

    def _parameter_file(self, *, large: bool) -> str:
        lines = [f"RUNS = {self.runs}", f"SEED = {self.seed}"]
        if self.max_trials is not None:
            lines.append(f"MAX_TRIALS = {self.max_trials}")
        if self.initial_period is not None:
            lines.append(f"INITIAL_PERIOD = {self.initial_period}")
        if not self.subgradient or large:
            lines.append("SUBGRADIENT = NO")
        if self.max_candidates is not None:
            lines.append(f"MAX_CANDIDATES = {self.max_candidates}")
        if large:
            lines.append("CANDIDATE_SET_TYPE = DELAUNAY")
        elif self.candidate_set_type is not None:
            lines.append(f"CANDIDATE_SET_TYPE = {self.candidate_set_type}")
        if self.ascent_candidates is not None:
            lines.append(f"ASCENT_CANDIDATES = {self.ascent_candidates}")
        if self.initial_tour_algorithm is not None:
            lines.append(f"INITIAL_TOUR_ALGORITHM = {self.initial_tour_algorithm}")
        lines.append("PROBLEM_FILE = :stdin:")
        return "\n".join(lines) + "\n"

    def order(self, depot: np.ndarray, stops: np.ndarray) -> np.ndarray:
        depot, stops = as_tour_arrays(depot, stops)
        tiny = closed_form_order(depot, stops)
        if tiny is not None:
            return tiny
        return self.native_order(depot, stops)

    def native_order(self, depot: np.ndarray, stops: np.ndarray) -> np.ndarray:
        """The order LKH finds, even for tours the closed form would solve (for tuning)."""
        depot, stops = as_tour_arrays(depot, stops)
        if len(stops) <= 2:  # LKH needs at least three nodes; every order is optimal
            return np.arange(len(stops))
        unit = unit_frame(depot, stops)
        if unit is None:  # all stops on the depot: every order is optimal (length 0)
            return np.arange(len(stops))
        scaled = unit * COORDINATE_RANGE
        # Stops that LKH's integer grid cannot tell apart are one node for it (zero-length
        # edges make it slow, see routing.coincident); they are visited consecutively.
        groups = group_coincident(np.rint(scaled[1:]))
        if groups is not None:
            if groups.num_distinct <= 2:
                return groups.expand(np.arange(groups.num_distinct))
            kept = np.concatenate([[0], groups.representatives + 1])
            return groups.expand(self._solve_scaled(scaled[kept]))
        return self._solve_scaled(scaled)

    def _solve_scaled(self, scaled: np.ndarray) -> np.ndarray:
        """LKH on depot + stops already in its integer range; the order of the stops."""
        problem = (
            f"TYPE : TSP\nDIMENSION : {len(scaled)}\n"
            "EDGE_WEIGHT_TYPE : EUC_2D\nNODE_COORD_SECTION\n"
            + "".join(f"{i + 1} {x:.2f} {y:.2f}\n" for i, (x, y) in enumerate(scaled.tolist()))
        )
        large = self.large_tour_stops is not None and len(scaled) - 1 > self.large_tour_stops
        parameters = self.large_tour_parameters if large else self.parameters
        return _solve_native(parameters, problem, len(scaled))

    def order_matrix(self, block: np.ndarray) -> np.ndarray:
        """LKH on one tour's cost block (node 0 the depot; ATSP when asymmetric)."""
        block = np.asarray(block, dtype=np.float64)
        tiny = matrix_closed_form_order(block)
        if tiny is not None:
            return tiny
        if float(block.max()) == 0.0:  # every order costs nothing
            return np.arange(len(block) - 1)
        text = explicit_problem(block)
        parameters = self.atsp_parameters if "TYPE : ATSP" in text[:16] else self.parameters
        return _solve_native(parameters, text, len(block))  # an ATSP tour keeps its direction


def _solve_native(parameters: str, problem: str, nodes: int) -> np.ndarray:
    """LKH on a TSPLIB problem whose node 1 is the depot; the order of the other nodes."""
    with _native_lock:
        tour = _native.solve_problem(parameters, problem)
    tour = np.asarray(tour, dtype=np.int64) - 1
    if len(tour) != nodes or set(tour.tolist()) != set(range(nodes)):
        raise RoutingError(f"LKH returned a malformed tour of {len(tour)} nodes")
    start = int(np.flatnonzero(tour == 0)[0])
    return np.roll(tour, -start)[1:] - 1  # drop the depot, back to stop indices


def solve_tsplib(text: str, runs: int = 1, seed: int = 12345) -> list[int]:
    """LKH on a TSPLIB problem exactly as written (its own, e.g. rounded, metric).

    Returns the tour as 0-based node indices starting at node 0. For checks against published
    TSPLIB optima; the service routes through ``LKHSolver``, which works on unrounded
    distances.
    """
    parameters = f"RUNS = {runs}\nSEED = {seed}\nPROBLEM_FILE = :stdin:\n"
    with _native_lock:
        tour = [int(node) - 1 for node in _native.solve_problem(parameters, text)]
    start = tour.index(0)
    return tour[start:] + tour[:start]
