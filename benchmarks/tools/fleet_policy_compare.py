"""A candidate checkpoint against the shipped one on the sets a fleet sends, through the
service's Solver on the fast path (no search, so no number here depends on the machine's
speed; timings are not reported):

    .venv/bin/python benchmarks/tools/fleet_policy_compare.py CANDIDATE [K] [PLAIN_K] [SETS]

For each of the 12 constrained and the 4 warehouse / one-way sets (their first K instances,
default 10, the benchmark's own seeds): the mean makespan of the policy alone (companion off:
its repaired proposal, the insertion construction off, ``GNPN_COMPANION=false``) for the
shipped model and the candidate, against the sweep / nearest-depot allocation through the
same pipeline (repaired, no insertion either); and the fast path as served (companion on)
with how often each allocator's proposal was the one served (``allocated_by``). Then, on the
first PLAIN_K instances (default 20) of every plain protocol and fleet set, whether the
candidate's greedy allocations equal the shipped model's (a run with ``fleet_weights_only``
must leave them equal), and the mean greedy max tour of both where they differ.

SETS (a comma list of set or group names, e.g. ``shipments``) replaces the 16 sets. On a
shipment set (``pd-*``) the insertion from empty routes always competes, companion off or not
(``Solver``: shipments are planned by ``heuristics.shipments``), so its "alone" columns are the
policy's plan against the insertion, and "baseline" the sweep's plan against it.
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import numpy as np


def _solve_mean(solver, problems) -> tuple[float, Counter]:
    from service.solver import SolveOptions

    values, winners = [], Counter()
    for problem in problems:
        result = solver.solve(problem, SolveOptions(time_limit_ms=0))
        values.append(result.makespan)
        winners[result.allocated_by] += 1
    return float(np.mean(values)), winners


def main() -> int:
    from service.bench.instances import select_sets
    from service.factory import DEFAULT_MODEL_PATH, build_solver
    from service.policy.checkpoint import load_policy

    candidate_dir = Path(sys.argv[1])
    count = int(sys.argv[2]) if len(sys.argv) > 2 else 10
    plain_count = int(sys.argv[3]) if len(sys.argv) > 3 else 20
    shipped = load_policy(DEFAULT_MODEL_PATH, threads=1)
    candidate = load_policy(candidate_dir, threads=1)
    print(f"shipped {shipped.version} sha256 {shipped.sha256}")
    print(f"candidate {candidate.version} sha256 {candidate.sha256}\n")
    names = "constrained,warehouse-100x5,warehouse-200x10,warehouse-oneway-100x5,"
    names += "warehouse-oneway-200x10"
    if len(sys.argv) > 4:
        names = sys.argv[4]
    print(
        "| set | baseline | shipped alone | candidate alone | candidate / baseline "
        "| shipped served | candidate served | candidate served: allocated_by |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for bench_set in select_sets(names, count):
        problems = bench_set.problems()[:count]
        baseline = "nearest-depot" if bench_set.group == "matrix" else "baseline"
        base, _ = _solve_mean(build_solver(baseline, refine=False, construction=False), problems)
        row = [bench_set.name, f"{base:.4f}"]
        alone = {}
        for name, policy in (("shipped", shipped), ("candidate", candidate)):
            solver = build_solver(policy, refine=False, companion=False, construction=False)
            alone[name], _ = _solve_mean(solver, problems)
        row += [f"{alone['shipped']:.4f}", f"{alone['candidate']:.4f}"]
        row.append(f"{alone['candidate'] / base:.3f}")
        served = {}
        for name, policy in (("shipped", shipped), ("candidate", candidate)):
            served[name] = _solve_mean(build_solver(policy, refine=False), problems)
        row += [f"{served['shipped'][0]:.4f}", f"{served['candidate'][0]:.4f}"]
        row.append(", ".join(f"{k} {v}" for k, v in sorted(served["candidate"][1].items())))
        print("| " + " | ".join(row) + " |", flush=True)

    print("\n| plain set | instances | greedy allocations equal | shipped | candidate |")
    print("|---|---|---|---|---|")
    from service.routing.lkh import LKHSolver
    from service.routing.protocol import route_assignment

    lkh = LKHSolver()
    for bench_set in select_sets("protocol,fleets", plain_count):
        problems = bench_set.problems()[:plain_count]
        equal, old, new = 0, [], []
        for problem in problems:
            a = shipped.propose(problem, 0, 0)[0]
            b = candidate.propose(problem, 0, 0)[0]
            if np.array_equal(a, b):
                equal += 1
                continue
            old.append(route_assignment(problem, a, lkh).makespan(problem))
            new.append(route_assignment(problem, b, lkh).makespan(problem))
        shown = (f"{np.mean(old):.4f}", f"{np.mean(new):.4f}") if old else ("=", "=")
        print(f"| {bench_set.name} | {len(problems)} | {equal} | {shown[0]} | {shown[1]} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
