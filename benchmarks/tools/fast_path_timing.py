"""In-process fast-path timing of one checkout, to compare two commits on the same machine.

``.venv/bin/python benchmarks/tools/fast_path_timing.py [--repo DIR] [--rounds N]``

HTTP latencies move with the machine's load between runs; two commits timed back to back in
the same way tell whether a change itself costs time. ``--repo`` imports ``service`` from that
checkout (e.g. ``git worktree add /tmp/base <rev>``), default this one. Prints the p50 of
``Solver.solve`` (policy + LKH, in-process LKH, no search) per size on seeded instances.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

SIZES = ((50, 5), (100, 10), (200, 10), (1000, 10))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repo", type=Path, default=Path(__file__).resolve().parents[2])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    sys.path.insert(0, str(args.repo.resolve()))
    import numpy as np

    from service.core import random_problem
    from service.factory import build_solver
    from service.solver import SolveOptions

    solver = build_solver()
    print(f"checkout {args.repo.resolve()}")
    for n, m in SIZES:
        count = 30 if n <= 200 else 8
        problems = [random_problem(np.random.default_rng([3, i]), n, m) for i in range(count)]
        solver.solve(problems[0], SolveOptions())  # warm-up
        times = []
        for _ in range(args.rounds):
            for problem in problems:
                began = time.perf_counter()
                solver.solve(problem, SolveOptions())
                times.append(time.perf_counter() - began)
        print(f"n={n} m={m}: p50 {np.median(times) * 1e3:.1f} ms over {len(times)} solves")


if __name__ == "__main__":
    main()
