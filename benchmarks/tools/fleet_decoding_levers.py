"""What each step of the fleet decoding is worth: the policy alone, the steps added one by one.

    .venv/bin/python benchmarks/tools/fleet_decoding_levers.py [K] [SETS] [MODEL]

On the first K instances (default 10; the benchmark's own seeds) of each set (default: the 12
constrained and the 4 warehouse / one-way sets), the mean makespan of the policy alone
(repaired, no companion, no insertion: what ``GNPN_COMPANION=false`` serves; fast path, so no
number depends on the machine's speed) over the repaired sweep / nearest-depot allocation's,
for MODEL (default the shipped one) decoded

* as before fleets were decoded (``fleet_decoding=False``, no blind rival),
* then with each step of ``policy.decoding.FleetDecoding`` added in turn: service times in the
  charges, the sets handed to the robots that fit them, the arbiter ranking estimated
  durations, the re-cut around skilled tasks, one and two balancing rounds,
* and last with the blind reading's rival too (what the service runs).

Columns are cumulative: each adds its step to the one on its left. Lower is better; the
target is 0.97.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

SETS = "constrained,warehouse-100x5,warehouse-200x10,warehouse-oneway-100x5,warehouse-oneway-200x10"


def main() -> int:
    from service.bench.instances import select_sets
    from service.factory import DEFAULT_MODEL_PATH, build_solver
    from service.policy.checkpoint import load_policy
    from service.policy.decoding import FleetDecoding
    from service.policy.policy import GnpnPolicy
    from service.solver import SolveOptions

    count = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    names = sys.argv[2] if len(sys.argv) > 2 else SETS
    model = Path(sys.argv[3]) if len(sys.argv) > 3 else DEFAULT_MODEL_PATH
    base = load_policy(model, threads=1)
    steps = [
        ("before", None),
        ("+ service charges", FleetDecoding(True, False, False, 0, False)),
        ("+ matching", FleetDecoding(True, True, False, 0, False)),
        ("+ duration judge", FleetDecoding(True, True, False, 0, True)),
        ("+ skill re-cut", FleetDecoding(True, True, True, 0, True)),
        ("+ 1 balancing round", FleetDecoding(True, True, True, 1, True)),
        ("+ 2 balancing rounds", FleetDecoding(True, True, True, 2, True)),
        ("+ blind rival (served)", FleetDecoding()),
    ]
    policies = []
    for label, decoding in steps:
        rival = label.startswith("+ blind")
        if decoding is None:
            policy = GnpnPolicy(base.network, base.card, blind_rival=False, fleet_decoding=False)
        else:
            policy = GnpnPolicy(base.network, base.card, blind_rival=rival, fleet_steps=decoding)
        policies.append(build_solver(policy, refine=False, companion=False, construction=False))
    print(f"model {base.version}, sha256 {base.sha256}; first {count} instances per set\n")
    print("| set | " + " | ".join(label for label, _ in steps) + " |")
    print("|---|" + "---|" * len(steps))
    for bench_set in select_sets(names):
        problems = bench_set.problems()[:count]
        name = "nearest-depot" if bench_set.group == "matrix" else "baseline"
        reference = build_solver(name, refine=False, construction=False)
        baseline = np.mean([reference.solve(p, SolveOptions()).makespan for p in problems])
        cells = [
            np.mean([solver.solve(p, SolveOptions()).makespan for p in problems]) / baseline
            for solver in policies
        ]
        print(f"| {bench_set.name} | " + " | ".join(f"{c:.4f}" for c in cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
