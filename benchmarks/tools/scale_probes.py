"""Development measurements behind docs/search-at-scale.md (not tables of record).

    .venv/bin/python benchmarks/tools/scale_probes.py bounds [--set uniform-1000x10] [--instance 1]
    .venv/bin/python benchmarks/tools/scale_probes.py split [--set uniform-1000x10] [--instances 2]

``bounds``: the Lagrangian bound after 0 (the plain forest bound), 50, 100, 150, 200 and 600
subgradient steps on one instance, with the farthest round trip and the time of each run.

``split``: per instance, the giant LKH tour with and without LKH's ascent (time, length), the
split's time and longest arc, and the routed split start's makespan against the equal-count
sweep + LKH start. Timed on a shared machine: noisy.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _bounds(args: argparse.Namespace) -> None:
    from service.bench.bounds import BoundParams, instance_bound
    from service.bench.instances import select_sets

    problem = select_sets(args.set, args.instance + 1)[0].problems()[args.instance]
    print(f"{args.set} instance {args.instance}")
    print("| steps | farthest round trip | plain forest | Lagrangian | steps run | seconds |")
    print("|---|---|---|---|---|---|")
    for steps in (0, 50, 100, 150, 200, 600):
        began = time.perf_counter()
        bound = instance_bound(problem, BoundParams(iterations=steps))
        assert bound is not None and bound.lagrangian is not None and bound.forest is not None
        print(
            f"| {steps} | {bound.farthest_round_trip:.4f} | {bound.forest:.4f} | "
            f"{bound.lagrangian:.4f} | {bound.iterations} | {time.perf_counter() - began:.2f} |"
        )


def _tour_length(problem, cycle: np.ndarray) -> float:
    path = np.vstack([problem.depots[0], problem.tasks[cycle], problem.depots[0]])
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


def _split(args: argparse.Namespace) -> None:
    from service.bench.instances import select_sets
    from service.heuristics.allocators import sweep_allocation
    from service.routing import LKHSolver, route_assignment
    from service.search.split import giant_tour, split_cycle

    solver = LKHSolver()
    print(f"{args.set} (noisy: shared machine)")
    print(
        "| instance | giant tour with ascent (s, length) | without ascent (s, length) | "
        "split (s) | longest arc | split start routed | sweep start routed |"
    )
    print("|---|---|---|---|---|---|---|")
    for index, problem in enumerate(select_sets(args.set, args.instances)[0].problems()):
        began = time.perf_counter()
        full = np.asarray(solver.order(problem.depots[0], problem.tasks), dtype=np.int64)
        full_s = time.perf_counter() - began
        began = time.perf_counter()
        cheap = giant_tour(problem, solver)  # the split's own: no ascent beyond 100 stops
        cheap_s = time.perf_counter() - began
        began = time.perf_counter()
        assignment, longest = split_cycle(
            problem.depots[0], problem.tasks, cheap, problem.num_robots
        )
        split_s = time.perf_counter() - began
        routed = route_assignment(problem, assignment, solver).lengths(problem).max()
        sweep = route_assignment(problem, sweep_allocation(problem), solver)
        print(
            f"| {index} | {full_s:.2f}, {_tour_length(problem, full):.3f} | {cheap_s:.2f}, "
            f"{_tour_length(problem, cheap):.3f} | {split_s:.3f} | {longest:.4f} | "
            f"{routed:.4f} | {sweep.lengths(problem).max():.4f} |"
        )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="probe", required=True)
    bounds = sub.add_parser("bounds")
    bounds.add_argument("--set", default="uniform-1000x10")
    bounds.add_argument("--instance", type=int, default=1)
    split = sub.add_parser("split")
    split.add_argument("--set", default="uniform-1000x10")
    split.add_argument("--instances", type=int, default=2)
    args = parser.parse_args()
    (_bounds if args.probe == "bounds" else _split)(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
