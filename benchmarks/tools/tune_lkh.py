"""Measure LKH parameter settings on the same random tours: mean length and time per tour.

    .venv/bin/python benchmarks/tools/tune_lkh.py [--instances 20] [--sizes 5 10 20 50 100 200]

Every setting solves exactly the same tours (depot and stops uniform in the unit square, drawn
from one seed per size), so the length column compares like with like. LKH itself is measured
(``LKHSolver.native_order``), also on tours that ``LKHSolver.order`` solves by exact
enumeration instead (up to ``EXACT_MAX_STOPS`` stops); that path gets its own last row.
Lengths are shown as the gap in percent to LKH's shipped defaults (``LKHSolver.lkh_defaults()``);
times are CPU milliseconds per tour (``time.process_time``: LKH is single-threaded and the
machine may be shared, so CPU time is steadier than wall time), the best of ``--repeats``
passes.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from service.core.solution import tour_length
from service.routing.exact import EXACT_MAX_STOPS, closed_form_order
from service.routing.lkh import LKHSolver

EXACT_ROW = f"exact enumeration (<= {EXACT_MAX_STOPS} stops)"

#: Candidate settings: name -> LKHSolver keyword arguments on top of LKH's shipped defaults.
SETTINGS: dict[str, dict] = {
    "default": {},
    "RUNS=3": {"runs": 3},
    "MAX_TRIALS=10": {"max_trials": 10},
    "SUBGRADIENT=NO": {"subgradient": False},
    "INITIAL_PERIOD=10": {"initial_period": 10},
    "MAX_CANDIDATES=4": {"max_candidates": 4},
    "ASCENT_CANDIDATES=20": {"ascent_candidates": 20},
    "CANDIDATE_SET=DELAUNAY": {"candidate_set_type": "DELAUNAY"},
    "INITIAL_TOUR=GREEDY": {"initial_tour_algorithm": "GREEDY"},
    "T10 P10": {"max_trials": 10, "initial_period": 10},
    "T10 SG=NO": {"max_trials": 10, "subgradient": False},
    "T10 P10 A20": {"max_trials": 10, "initial_period": 10, "ascent_candidates": 20},
    "T1 P10 A20 GREEDY": {
        "max_trials": 1,
        "initial_period": 10,
        "ascent_candidates": 20,
        "initial_tour_algorithm": "GREEDY",
    },
    "T3 P10 A20 GREEDY": {
        "max_trials": 3,
        "initial_period": 10,
        "ascent_candidates": 20,
        "initial_tour_algorithm": "GREEDY",
    },
    "T10 P10 A20 GREEDY": {
        "max_trials": 10,
        "initial_period": 10,
        "ascent_candidates": 20,
        "initial_tour_algorithm": "GREEDY",
    },
    "T10 P10 A20 GREEDY DELAUNAY": {
        "max_trials": 10,
        "initial_period": 10,
        "ascent_candidates": 20,
        "initial_tour_algorithm": "GREEDY",
        "candidate_set_type": "DELAUNAY",
    },
    # T5 P10 A20 GREEDY, the defaults shipped in LKHSolver:
    "tuned = LKHSolver()": None,
}


def random_tours(size: int, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng([seed, size])
    return [(rng.random(2), rng.random((size, 2))) for _ in range(count)]


def measure(
    order: Callable[[np.ndarray, np.ndarray], np.ndarray],
    tours: list[tuple[np.ndarray, np.ndarray]],
    repeats: int,
) -> tuple[float, float]:
    """(mean tour length, best-of-``repeats`` CPU milliseconds per tour)."""
    best = np.inf
    lengths: list[float] = []
    for _ in range(repeats):
        start = time.process_time()
        orders = [order(depot, stops) for depot, stops in tours]
        best = min(best, (time.process_time() - start) * 1e3 / len(tours))
        lengths = [
            tour_length(depot, stops[order])
            for (depot, stops), order in zip(tours, orders, strict=True)
        ]
    return float(np.mean(lengths)), float(best)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[5, 10, 20, 50, 100, 200])
    parser.add_argument("--instances", type=int, default=20, help="tours per size")
    parser.add_argument("--repeats", type=int, default=2, help="timing passes (best is kept)")
    parser.add_argument("--seed", type=int, default=2024)
    parser.add_argument("--only", nargs="*", help="names of settings to run (default: all)")
    args = parser.parse_args(argv)

    names = [name for name in SETTINGS if not args.only or name in args.only or name == "default"]
    tours = {size: random_tours(size, args.instances, args.seed) for size in args.sizes}
    results: dict[str, dict[int, tuple[float, float]]] = {}
    for name in names:
        overrides = SETTINGS[name]
        if overrides is None:
            solver = LKHSolver()
        else:
            solver = replace(LKHSolver.lkh_defaults(), **overrides)
        results[name] = {
            size: measure(solver.native_order, tours[size], args.repeats) for size in args.sizes
        }
    exact_sizes = [size for size in args.sizes if size <= EXACT_MAX_STOPS]
    if exact_sizes:
        names.append(EXACT_ROW)
        results[EXACT_ROW] = {
            size: measure(closed_form_order, tours[size], args.repeats) for size in exact_sizes
        }

    reference = results["default"]
    width = max(len(name) for name in names)
    print(f"{args.instances} tours per size, seed {args.seed}; gap % to default | CPU ms per tour")
    header = " ".join(f"{f'n={size}':>16}" for size in args.sizes)
    print(f"{'setting':<{width}} {header} {'max gap %':>9} {'10x100 ms':>9}")
    for name in names:
        cells = []
        gaps = []
        for size in args.sizes:
            if size not in results[name]:
                cells.append("-")
                continue
            length, ms = results[name][size]
            gap = 100.0 * (length / reference[size][0] - 1.0)
            gaps.append(gap)
            cells.append(f"{gap:+7.3f} |{ms:7.2f}")
        ten = f"{10 * results[name][100][1]:9.1f}" if 100 in results[name] else f"{'-':>9}"
        print(f"{name:<{width}} {' '.join(f'{c:>16}' for c in cells)} {max(gaps):+9.3f} {ten}")
    print(f"default mean lengths: {', '.join(f'{reference[s][0]:.4f}' for s in args.sizes)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
