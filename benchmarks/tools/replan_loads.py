"""Re-planning a delivery fleet that carries goods: fast path against search, and how often the
search's plan breaks the start reserve it does not read.

    .venv/bin/python benchmarks/tools/replan_loads.py [COUNT] [ITERATIONS]

Seeded live fleets (``live_fleet`` below): 5 robots, 30 one-tote shipments and 10 plain
tasks (half of them deliver a tote loaded at the start), capacity 2 or 3 totes. Every robot
carries one shipment (its pickup at the robot's start, as ``api.mapping`` places it); the
even robots have committed its drop (their start keeps room for it: a start reserve of one
tote), the odd ones the pickup of another shipment.
The served solver (``gnpn``) answers each on its fast path and with the search
(``max_iterations`` ITERATIONS, default 20: the answer does not depend on the machine's
speed). One row per capacity: mean makespans, left-out nodes, invalid answers (validated on
the original problem: ``Solution.validate``, ``violations`` and the independent
``bench.validator.check``), and how many times the search, started from the fast path's plan
of the reduced problem, returned a plan that breaks ``Constraints.start_reserve`` (the solver
then repairs that plan with the exact insertion and answers the better of it and the fast
path's plan; ``Solver._solve_plain``).
"""

from __future__ import annotations

import sys

import numpy as np

from service.core import Constraints, Problem


def live_fleet(seed: int, capacity: float) -> tuple[Problem, tuple[tuple[int, ...], ...]]:
    """The fleet described in the module docstring, and its committed chains."""
    rng = np.random.default_rng(seed)
    robots, plain, count = 5, 10, 30
    depots = rng.random((robots, 2))
    n = plain + 2 * count
    tasks = rng.random((n, 2))
    delivery = np.zeros((n, 1))
    delivery[:plain:2] = 1.0
    amount = np.zeros((n, 1))
    amount[plain:] = 1.0
    pair = np.full(n, -1)
    pickups = plain + 2 * np.arange(count)
    pair[pickups], pair[pickups + 1] = pickups + 1, pickups
    tasks[pickups[:robots]] = depots  # carried: picked up at the robot's start
    rules = Constraints(
        robots,
        n,
        capacity=np.full((robots, 1), capacity),
        delivery=delivery,
        amount=amount,
        pair=pair,
    )
    chains = [
        (int(pickups[j]), int(pickups[j]) + 1 if j % 2 == 0 else int(pickups[robots + j]))
        for j in range(robots)
    ]
    return Problem(depots, tasks, constraints=rules), tuple(chains)


def main() -> int:
    from service.bench.validator import check
    from service.core import InvalidSolutionError, Solution
    from service.core.commitments import reduce
    from service.core.feasibility import violations
    from service.core.objective import Objective
    from service.factory import build_solver
    from service.solver import SolveOptions

    count = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    iterations = int(sys.argv[2]) if len(sys.argv) > 2 else 20
    solver = build_solver("gnpn")
    assert solver.refiner is not None
    print(
        "| capacity | instances | fast makespan | refined makespan | left out fast / refined "
        "| invalid | search broke the start reserve |"
    )
    print("|---|---|---|---|---|---|---|")
    for capacity in (2.0, 3.0):
        fast_spans, refined_spans, left, invalid, broke = [], [], [0, 0], 0, 0
        for seed in range(count):
            problem, chains = live_fleet(100 + seed, capacity)
            fast = solver.solve(problem, SolveOptions(committed=chains))
            refined = solver.solve(
                problem,
                SolveOptions(committed=chains, time_limit_ms=600_000, max_iterations=iterations),
            )
            for k, result in enumerate((fast, refined)):
                left[k] += len(result.unassigned)
                try:
                    result.solution.validate(problem, allow_unassigned=True)
                    bad = bool(violations(problem, result.solution)) or bool(
                        check(problem, result.solution, require_all=False).violations
                    )
                except InvalidSolutionError:
                    bad = True
                invalid += int(bad)
            fast_spans.append(fast.makespan)
            refined_spans.append(refined.makespan)
            # the search alone on the reduced problem, from the fast path's plan
            reduced = reduce(problem, chains)
            start = Solution.from_lists(
                [
                    reduced.to_reduced(route[len(chain) :])
                    for route, chain in zip(fast.solution.routes, chains)
                ]
            )
            searched = solver.refiner.refine(
                reduced.problem, [start], Objective(), float("inf"), 0, iterations
            )
            broke += int(bool(searched.solution.load_violations(reduced.problem)))
        print(
            f"| {capacity:g} | {count} | {np.mean(fast_spans):.4f} | {np.mean(refined_spans):.4f} "
            f"| {left[0]} / {left[1]} | {invalid} | {broke} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
