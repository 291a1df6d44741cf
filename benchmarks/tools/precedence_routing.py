"""Routing and allocation with shipments: the fast path's choices measured side by side.

    .venv/bin/python benchmarks/tools/precedence_routing.py [COUNT] [SIZES]

On seeded shipment families (``core.generators.random_shipments``: uniform and clustered
pairs, capacities 1, 3 and unlimited; SIZES ``50x5,100x10`` by default, COUNT instances each,
default 3), two tables:

1. routing: the same allocation (sweep over every node, each pair on its pickup's robot)
   routed with precedence by LKH's order repaired (``lkh``) or by cheapest pair insertion per
   robot (``insertion``), each followed by the same global reinsertion; mean makespan, mean
   milliseconds, left-out nodes and invalid answers (``Solution.validate`` + ``violations``);
2. allocation: the policy (gnpn) over every node with the pair on its pickup's robot
   (``gnpn/pickup``) or on the cheaper of the two robots (``gnpn/cheaper``); the policy, sweep
   and nearest depot allocating each shipment as one unit at its middle point (``gnpn/units``,
   ``sweep/units``, ``nearest/units``; the policy's time included in its row); and cheapest
   insertion from empty routes (``construct``); each planned the same way
   (``heuristics.shipments.plan``);
3. the served fast path (``build_solver("gnpn")``, ``time_limit_ms = 0``: the policy's and
   the companion's allocations of units planned, and the construction; the best answer):
   its makespan, the median wall-clock and CPU (``time.process_time``) milliseconds of
   three solves after a warm-up, and which candidate won.

    .venv/bin/python benchmarks/tools/precedence_routing.py COUNT SIZES rules

runs only the served fast path on two more families per size: pairs with time windows (width
1.5, ``random_shipments(window_width=1.5)``, capacity 2) and pairs on a warehouse matrix
(``core.warehouse``, capacity 2): makespan, left-out nodes, invalid answers, medians of wall
and CPU milliseconds.

Times are wall-clock on whatever else runs on the machine: comparable within one run only.
"""

from __future__ import annotations

import statistics
import sys
import time


def fast_path(served, problem):
    """The served fast path's answer and its median wall and CPU milliseconds over 3 solves,
    after a warm-up."""
    from service.solver import SolveOptions

    served.solve(problem, SolveOptions())  # warm-up
    walls, cpus = [], []
    for _ in range(3):
        began, began_cpu = time.perf_counter(), time.process_time()
        result = served.solve(problem, SolveOptions())
        walls.append((time.perf_counter() - began) * 1e3)
        cpus.append((time.process_time() - began_cpu) * 1e3)
    return result, statistics.median(walls), statistics.median(cpus)


def main() -> int:
    import numpy as np

    from service.core import InvalidSolutionError, Objective
    from service.core.feasibility import violations
    from service.core.generators import random_shipments
    from service.factory import build_allocator, build_solver
    from service.heuristics import nearest_depot_allocation, shipments, sweep_allocation
    from service.routing import LKHSolver

    if len(sys.argv) > 3 and sys.argv[3] == "rules":
        return rules_table()
    count = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    sizes = [
        tuple(int(v) for v in size.split("x"))
        for size in (sys.argv[2] if len(sys.argv) > 2 else "50x5,100x10").split(",")
    ]
    lkh, objective = LKHSolver(), Objective()
    policy = build_allocator("gnpn", None)
    families = [
        (layout, capacity)
        for layout in ("uniform", "clustered")
        for capacity in (1.0, 3.0, float("inf"))
    ]

    def plan_variant(name, problem, units, proposed):
        """One variant's plan of ``problem`` (see the module docstring)."""
        if name in ("lkh", "insertion"):
            return shipments.plan(problem, sweep_allocation(problem), lkh, objective, routing=name)
        if name == "gnpn/units":
            together = shipments.unit_assignment(problem, policy.propose(units, 0, 0)[0])
            return shipments.plan(problem, together, lkh, objective)
        if name.startswith("gnpn/"):
            rule = name.split("/")[1]
            return shipments.plan(problem, proposed, lkh, objective, rule=rule)
        if name == "construct":
            return shipments.construct(problem, objective)
        allocate = sweep_allocation if name == "sweep/units" else nearest_depot_allocation
        together = shipments.unit_assignment(problem, allocate(units))
        return shipments.plan(problem, together, lkh, objective)

    def measure(name, problem, units, proposed):
        began = time.perf_counter()
        solution = plan_variant(name, problem, units, proposed)
        spent = (time.perf_counter() - began) * 1e3
        invalid = 0
        try:
            solution.validate(problem, allow_unassigned=True)
            invalid = int(bool(violations(problem, solution)))
        except InvalidSolutionError:
            invalid = 1
        left = len(solution.unassigned(problem.num_tasks))
        return solution.makespan(problem), spent, left, invalid

    served = build_solver("gnpn", refine=False)
    served_rows: dict[tuple, list] = {}
    winners: dict[tuple, list] = {}

    routing_rows: dict[tuple, list] = {}
    allocation_rows: dict[tuple, list] = {}
    allocations = (
        "gnpn/pickup",
        "gnpn/cheaper",
        "gnpn/units",
        "sweep/units",
        "nearest/units",
        "construct",
    )
    for shipments_count, robots in sizes:
        for layout, capacity in families:
            for k in range(count):
                rng = np.random.default_rng([shipments_count, robots, k])
                problem = random_shipments(rng, shipments_count, robots, capacity, layout=layout)
                family = (f"{shipments_count}x{robots}", layout, capacity)
                units = shipments.unit_points(problem)
                proposed = policy.propose(problem, 0, 0)[0]
                for name in ("lkh", "insertion"):
                    row = measure(name, problem, units, proposed)
                    routing_rows.setdefault((*family, name), []).append(row)
                for name in allocations:
                    row = measure(name, problem, units, proposed)
                    allocation_rows.setdefault((*family, name), []).append(row)
                result, wall, cpu = fast_path(served, problem)
                left = len(result.unassigned)
                served_rows.setdefault((*family, "served"), []).append(
                    (result.makespan, wall, left, 0, cpu)
                )
                winners.setdefault((*family, "served"), []).append(result.allocated_by)

    def table(title, rows):
        print(f"\n{title}")
        print(
            f"{'size':>7} {'layout':>9} {'cap':>4} {'variant':>14} {'makespan':>9} "
            f"{'ms':>7} {'left':>5} {'invalid':>7}"
        )
        for (size, layout, capacity, name), values in rows.items():
            array = np.array(values)
            print(
                f"{size:>7} {layout:>9} {capacity:>4g} {name:>14} {array[:, 0].mean():>9.3f} "
                f"{array[:, 1].mean():>7.0f} {int(array[:, 2].sum()):>5} "
                f"{int(array[:, 3].sum()):>7}"
            )

    print(f"{count} instances per family")
    table(
        "routing with precedence (same allocation: sweep, pair on its pickup's robot)", routing_rows
    )
    table("allocation of pairs (each planned with heuristics.shipments.plan)", allocation_rows)
    print("\nserved fast path (gnpn, time_limit_ms = 0; medians of 3 solves)")
    print(
        f"{'size':>7} {'layout':>9} {'cap':>4} {'makespan':>9} {'wall ms':>8} {'cpu ms':>7} "
        f"{'left':>5}  won by"
    )
    for key, values in served_rows.items():
        size, layout, capacity, _ = key
        array = np.array(values)
        won = ",".join(sorted(set(winners[key])))
        print(
            f"{size:>7} {layout:>9} {capacity:>4g} {array[:, 0].mean():>9.3f} "
            f"{np.median(array[:, 1]):>8.0f} {np.median(array[:, 4]):>7.0f} "
            f"{int(array[:, 2].sum()):>5}  {won}"
        )
    return 0


def rules_table() -> int:
    """The served fast path with windows and on a matrix (see the module docstring)."""
    import numpy as np

    from service.core import Constraints
    from service.core.feasibility import violations
    from service.core.generators import random_shipments
    from service.core.warehouse import warehouse_problem
    from service.factory import build_solver

    count = int(sys.argv[1])
    sizes = [tuple(int(v) for v in size.split("x")) for size in sys.argv[2].split(",")]
    served = build_solver("gnpn", refine=False)
    print(f"{count} instances per family; served fast path (gnpn, time_limit_ms = 0)")
    print(
        f"{'size':>7} {'family':>9} {'makespan':>9} {'left':>5} {'invalid':>7} "
        f"{'wall ms':>8} {'cpu ms':>7}"
    )
    for shipments_count, robots in sizes:
        for family in ("windows", "matrix"):
            rows = []
            for k in range(count):
                rng = np.random.default_rng([shipments_count, robots, k, 7])
                if family == "windows":
                    problem = random_shipments(rng, shipments_count, robots, 2.0, window_width=1.5)
                else:
                    base, _ = warehouse_problem(rng, 2 * shipments_count, robots)
                    n = base.num_tasks
                    rules = Constraints(
                        robots,
                        n,
                        capacity=np.full((robots, 1), 2.0),
                        amount=np.ones((n, 1)),
                        pair=np.arange(n) ^ 1,
                    )
                    problem = base.with_constraints(rules)
                result, wall, cpu = fast_path(served, problem)
                invalid = int(bool(violations(problem, result.solution)))
                left = len(result.unassigned)
                rows.append(
                    (
                        result.makespan,
                        left,
                        invalid,
                        wall,
                        cpu,
                    )
                )
            array = np.array(rows)
            print(
                f"{shipments_count}x{robots:<3} {family:>9} {array[:, 0].mean():>9.3f} "
                f"{int(array[:, 1].sum()):>5} {int(array[:, 2].sum()):>7} "
                f"{np.median(array[:, 3]):>8.0f} {np.median(array[:, 4]):>7.0f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
