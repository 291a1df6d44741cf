"""Where the search's time goes at scale: cProfile of one reproducible refine.

    .venv/bin/python benchmarks/tools/search_profile.py [--set uniform-500x10] [--iterations 60]
        [--top 25]

Solves instance 0 of the set with the sweep start and the search for a fixed number of
ruin-and-recreate iterations (``max_iterations``: the same work whatever the machine's load),
then prints the search's statistics and the functions with the most own time. The shares, not
the seconds, are what to read on a shared machine.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats


def main() -> int:
    from service.bench.instances import select_sets
    from service.factory import build_solver
    from service.solver import SolveOptions

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", default="uniform-500x10")
    parser.add_argument("--iterations", type=int, default=60)
    parser.add_argument("--top", type=int, default=25)
    args = parser.parse_args()
    problem = select_sets(args.set, 1)[0].problems()[0]
    solver = build_solver("baseline", search_workers=0)
    solver.solve(problem, SolveOptions(time_limit_ms=0))  # lazy init out of the profile
    profile = cProfile.Profile()
    profile.enable()
    options = SolveOptions(time_limit_ms=600_000, max_iterations=args.iterations, seed=0)
    result = solver.solve(problem, options)
    profile.disable()
    stats = result.search_stats
    assert stats is not None
    per_iteration = stats.seconds_per_iteration or 0.0
    print(
        f"{args.set} instance 0: {stats.iterations} iterations, {stats.improvements} "
        f"improvements, search {stats.seconds:.2f} s ({per_iteration * 1e3:.1f} ms per "
        f"iteration, starts' descents included), LKH {stats.lkh_calls} calls "
        f"{stats.lkh_seconds:.2f} s, makespan {result.makespan:.4f}"
    )
    pstats.Stats(profile).sort_stats("tottime").print_stats(args.top)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
