"""Which fast-path candidate wins on shipment problems: the allocators' plans or the insertion.

    .venv/bin/python benchmarks/tools/shipment_candidates.py [COUNT] [SIZES]

On seeded shipment families (``core.generators.random_shipments``: uniform and clustered
pairs, capacities 1, 2, 3 and unlimited, without and with time windows of width 1.5; SIZES
``20x3,50x5,100x10,200x20`` by default, COUNT instances each, default 2), three candidates of
the fast path are planned as the solver plans them: the policy's allocation of units
(``gnpn``), sweep's (``sweep``, the companion) and the cheapest pair insertion from empty
routes (``insertion``), each ranked as the solver ranks them (left-out tasks, then the
objective). One row per size and windows: how often each candidate ranked first (ties: the
first of gnpn, sweep, insertion) and the mean objective gap of the best allocator's plan to
the insertion's. ``service.solver.INSERTION_ONLY_UNITS`` rests on this table.
"""

from __future__ import annotations

import sys


def main() -> int:
    import numpy as np

    from service.core import Objective
    from service.core.generators import random_shipments
    from service.factory import build_allocator
    from service.heuristics import shipments, sweep_allocation
    from service.routing import LKHSolver
    from service.search.state import solution_rank

    count = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    sizes = [
        tuple(int(v) for v in size.split("x"))
        for size in (sys.argv[2] if len(sys.argv) > 2 else "20x3,50x5,100x10,200x20").split(",")
    ]
    objective, lkh = Objective(), LKHSolver()
    policy = build_allocator("gnpn", None)
    print(
        "| size | windows | instances | gnpn first | sweep first | insertion first | "
        "best allocator vs insertion |"
    )
    print("|---|---|---|---|---|---|---|")
    for num_shipments, robots in sizes:
        for width in (None, 1.5):
            wins = {"gnpn": 0, "sweep": 0, "insertion": 0}
            gaps = []
            for layout in ("uniform", "clustered"):
                for capacity in (1.0, 2.0, 3.0, np.inf):
                    for seed in range(count):
                        rng = np.random.default_rng(2000 + seed)
                        problem = random_shipments(
                            rng,
                            num_shipments,
                            robots,
                            capacity,
                            layout=layout,
                            window_width=width,
                        )
                        units = shipments.unit_points(problem)
                        plans = {
                            "gnpn": shipments.unit_assignment(
                                problem, policy.propose(units, 0, 0)[0]
                            ),
                            "sweep": shipments.unit_assignment(problem, sweep_allocation(units)),
                        }
                        candidates = {
                            name: shipments.plan(problem, a, lkh, objective)
                            for name, a in plans.items()
                        }
                        candidates["insertion"] = shipments.construct(problem, objective)
                        ranks = {
                            name: solution_rank(problem, plan, objective)
                            for name, plan in candidates.items()
                        }
                        wins[min(ranks, key=lambda name: ranks[name])] += 1
                        allocated = min(ranks["gnpn"], ranks["sweep"])
                        gaps.append(allocated[1] / ranks["insertion"][1] - 1.0)
            total = sum(wins.values())
            print(
                f"| {num_shipments}x{robots} | {'yes' if width else 'no'} | {total} | "
                f"{wins['gnpn']} | {wins['sweep']} | {wins['insertion']} | "
                f"{100 * float(np.mean(gaps)):+.1f} % |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
