"""Large instances: the phase-0 sector cut against its re-cuts towards equal estimated durations.

    .venv/bin/python benchmarks/tools/large_recut.py [K] [SETS] [ROUNDS]

Above ``decoding.ARBITER_MAX_TASKS`` tasks the served decoder has no arbiter over phases: it
cuts once, then (``large_rounds``, default ``LARGE_BALANCING_ROUNDS``) re-cuts that cut towards
equal estimated durations and keeps the best under the estimates. On the first K instances of
each set (default 10; sets default the plain sets above 300 tasks), the fast path's mean
makespan (the shipped model as served, ``build_solver("gnpn")``) over the sweep's
(``build_solver("baseline")``, the same fast path), for 0 to ROUNDS re-cuts (default 3), and
the median time of the policy's ``propose`` (the decoder's cost; a loaded machine inflates it).
Quality does not depend on the machine's speed; times do.
"""

from __future__ import annotations

import sys
import time

import numpy as np

SETS = "uniform-500x10,uniform-1000x10,uniform-1000x20,uniform-2000x20"


def main() -> int:
    from service.bench.instances import select_sets
    from service.factory import DEFAULT_MODEL_PATH, build_solver
    from service.policy.checkpoint import load_policy
    from service.policy.policy import GnpnPolicy
    from service.solver import SolveOptions

    count = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    names = sys.argv[2] if len(sys.argv) > 2 else SETS
    most = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    base = load_policy(DEFAULT_MODEL_PATH, threads=1)
    policies = [GnpnPolicy(base.network, base.card, large_rounds=r) for r in range(most + 1)]
    solvers = [build_solver(policy, refine=False) for policy in policies]
    sweep = build_solver("baseline", refine=False)
    print(f"model {base.version}, sha256 {base.sha256}; first {count} instances per set\n")
    header = " | ".join(f"{r} re-cuts" for r in range(most + 1))
    print(f"| set | sweep | {header} | propose ms, 0 → {most} re-cuts |")
    print("|---|---|" + "---|" * (most + 1) + "---|")
    for bench_set in select_sets(names):
        problems = bench_set.problems()[:count]
        reference = np.mean([sweep.solve(p, SolveOptions()).makespan for p in problems])
        cells, times = [], []
        for policy, solver in zip(policies, solvers):
            cells.append(np.mean([solver.solve(p, SolveOptions()).makespan for p in problems]))
            spent = []
            for problem in problems:
                began = time.perf_counter()
                policy.propose(problem, 0, 0)
                spent.append(time.perf_counter() - began)
            times.append(float(np.median(spent)) * 1e3)
        shown = " | ".join(f"{c:.4f} ({c / reference:.3f})" for c in cells)
        spans = " → ".join(f"{t:.0f}" for t in (times[0], times[-1]))
        print(f"| {bench_set.name} | {reference:.4f} | {shown} | {spans} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
