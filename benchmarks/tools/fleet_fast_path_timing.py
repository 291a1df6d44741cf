"""In-process fast-path time on the fleet sets, of one checkout, to compare two commits.

    .venv/bin/python benchmarks/tools/fleet_fast_path_timing.py [--repo DIR] [--instances 10]
        [--rounds 3] [--sets A,B,...]

``--repo`` imports ``service`` (and its ``model_store/gnpn``) from that checkout (e.g. a
``git archive`` of the release), default this one. For each set (default: the 12 constrained
and the 4 warehouse / one-way sets), the first K instances (the benchmark's seeds) are solved
as served (``build_solver("gnpn")``, fast path, in-process LKH) ROUNDS times after one warm-up
each; the table gives the p50 and p90 of the wall time per solve, and the policy's share (the
``inference_ms`` stage). Times move with the machine's load: run both checkouts back to back on
an otherwise idle machine and compare them, not numbers of record.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

SETS = "constrained,warehouse-100x5,warehouse-200x10,warehouse-oneway-100x5,warehouse-oneway-200x10"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repo", type=Path, default=Path(__file__).resolve().parents[2])
    parser.add_argument("--instances", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--sets", default=SETS)
    args = parser.parse_args()
    sys.path.insert(0, str(args.repo.resolve()))
    import numpy as np
    import torch

    from service.bench.instances import select_sets
    from service.factory import build_solver
    from service.solver import SolveOptions

    torch.set_num_threads(1)
    solver = build_solver("gnpn", refine=False)
    policy = solver.allocator
    print(f"repo {args.repo}, model {policy.version}")
    print("| set | p50 ms | p90 ms | policy p50 ms |")
    print("|---|---|---|---|")
    for bench_set in select_sets(args.sets):
        problems = bench_set.problems()[: args.instances]
        times, inference = [], []
        for problem in problems:
            solver.solve(problem, SolveOptions())  # warm-up
            for _ in range(args.rounds):
                began = time.perf_counter()
                result = solver.solve(problem, SolveOptions())
                times.append(time.perf_counter() - began)
                inference.append(result.timings_ms["inference_ms"])
        p50, p90 = np.percentile(times, [50, 90]) * 1e3
        print(f"| {bench_set.name} | {p50:.1f} | {p90:.1f} | {np.median(inference):.1f} |")


if __name__ == "__main__":
    main()
