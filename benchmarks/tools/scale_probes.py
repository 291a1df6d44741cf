"""Development measurements behind docs/search-at-scale.md (not tables of record).

    .venv/bin/python benchmarks/tools/scale_probes.py bounds [--set uniform-1000x10] [--instance 1]
    .venv/bin/python benchmarks/tools/scale_probes.py split [--set uniform-1000x10] [--instances 2]
    .venv/bin/python benchmarks/tools/scale_probes.py gathers
    .venv/bin/python benchmarks/tools/scale_probes.py quick [--size 2000x20]
    .venv/bin/python benchmarks/tools/scale_probes.py stages [--size 5000x50] \
        [--time-limit-ms 20000]

``bounds``: the Lagrangian bound after 0 (the plain forest bound), 50, 100, 150, 200 and 600
subgradient steps on one instance, with the farthest round trip and the time of each run.

``split``: per instance, the giant LKH tour with and without LKH's ascent (time, length), the
split's time and longest arc, and the routed split start's makespan against the equal-count
sweep + LKH start.

``gathers``: milliseconds per call of the distance gathers the search makes, on uniform points:
``np.hypot`` against ``sqrt(dx^2 + dy^2)`` against a full matrix's ``take`` (200 x 2000 pairs
among 2020 nodes), and the anywhere relocations' costs by pairwise lookups against one row per
source (100 sources x 1010 nodes), with whether the values agree.

``quick``: the quick order (``search.starts.quick_order``) of a sweep allocation's tours: its
seconds and makespan against LKH's; and its seconds on one tour of 5000 tasks.

``stages``: one served solve of a random instance (gnPN + companion + search, one core) under
cProfile: the solver's stage times and the functions with the most cumulative time.

Timed on a shared machine: noisy.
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


def _best_of(function, number: int = 50) -> float:
    import timeit

    return min(timeit.repeat(function, number=number, repeat=5)) / number * 1e3


def _gathers(args: argparse.Namespace) -> None:
    rng = np.random.default_rng(0)
    count = 2020
    x, y = rng.random(count), rng.random(count)
    a, b = rng.integers(0, count, 2000)[None, :], rng.integers(0, count, 200)[:, None]
    matrix = np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :])
    flat = matrix.ravel()

    def by_hypot():
        return np.hypot(x[a] - x[b], y[a] - y[b])

    def by_squares():
        dx, dy = x[a] - x[b], y[a] - y[b]
        return np.sqrt(dx * dx + dy * dy)

    def by_take():
        return flat.take(a * count + b)

    gap = np.abs(by_hypot() - by_squares()) / np.spacing(by_hypot())
    print(f"200 x 2000 distances among {count} nodes (ms per call)")
    print(
        f"np.hypot {_best_of(by_hypot):.2f}, sqrt(dx^2 + dy^2) {_best_of(by_squares):.2f}, "
        f"matrix take {_best_of(by_take):.2f}; largest difference {gap.max():.0f} ulp"
    )
    count = 1010
    small = np.ascontiguousarray(matrix[:count, :count])  # as the search's matrix: contiguous
    small_flat = small.ravel()
    nodes, after = rng.permutation(count), rng.permutation(count)
    sources = rng.integers(0, 1000, 100)
    base = small_flat.take(nodes * count + after)

    def pairwise():
        into = small_flat.take(nodes[None, :] * count + sources[:, None])
        return into + small_flat.take(sources[:, None] * count + after[None, :]) - base

    def rows():
        row = small.take(sources, axis=0)
        return row.take(nodes, axis=1) + row.take(after, axis=1) - base

    same = np.array_equal(pairwise(), rows())
    print(f"anywhere relocations, 100 sources x {count} nodes (ms per call)")
    print(f"pairwise {_best_of(pairwise):.2f}, rows {_best_of(rows):.2f}; the same values: {same}")


def _quick(args: argparse.Namespace) -> None:
    from service.core import Solution, random_problem
    from service.heuristics.allocators import sweep_allocation
    from service.routing import LKHSolver, route_assignment
    from service.search.starts import quick_order

    n, m = (int(v) for v in args.size.split("x"))
    problem = random_problem(np.random.default_rng(0), n, m)
    allocation = sweep_allocation(problem)
    began = time.perf_counter()
    routes = []
    for robot in range(m):
        tasks = np.flatnonzero(allocation == robot)
        routes.append(tuple(tasks[quick_order(problem, robot, tasks)].tolist()))
    seconds = time.perf_counter() - began
    quick = float(Solution(tuple(routes)).lengths(problem).max())
    began = time.perf_counter()
    lkh = float(route_assignment(problem, allocation, LKHSolver()).lengths(problem).max())
    lkh_seconds = time.perf_counter() - began
    print(
        f"({n}, {m}) sweep allocation: quick order {seconds:.3f} s, makespan {quick:.4f}; "
        f"LKH {lkh_seconds:.3f} s, makespan {lkh:.4f}"
    )
    single = random_problem(np.random.default_rng(1), 5000, 1)
    began = time.perf_counter()
    quick_order(single, 0, np.arange(5000))
    print(f"one tour of 5000 tasks: quick order {time.perf_counter() - began:.3f} s")


def _stages(args: argparse.Namespace) -> None:
    import cProfile
    import pstats

    import torch

    from service.core import random_problem
    from service.factory import build_solver
    from service.solver import SolveOptions

    torch.set_num_threads(1)
    n, m = (int(v) for v in args.size.split("x"))
    solver = build_solver("gnpn", search_workers=0)
    problem = random_problem(np.random.default_rng(0), n, m)
    profile = cProfile.Profile()
    began = time.perf_counter()
    profile.enable()
    result = solver.solve(problem, SolveOptions(time_limit_ms=args.time_limit_ms, seed=0))
    profile.disable()
    wall = time.perf_counter() - began
    stages = ", ".join(f"{k} {v:.0f}" for k, v in result.timings_ms.items())
    print(f"({n}, {m}) at {args.time_limit_ms} ms: wall {wall:.3f} s; {stages}")
    print(result.search_stats)
    pstats.Stats(profile).sort_stats("cumulative").print_stats(args.top)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="probe", required=True)
    bounds = sub.add_parser("bounds")
    bounds.add_argument("--set", default="uniform-1000x10")
    bounds.add_argument("--instance", type=int, default=1)
    split = sub.add_parser("split")
    split.add_argument("--set", default="uniform-1000x10")
    split.add_argument("--instances", type=int, default=2)
    sub.add_parser("gathers")
    quick = sub.add_parser("quick")
    quick.add_argument("--size", default="2000x20")
    stages = sub.add_parser("stages")
    stages.add_argument("--size", default="5000x50")
    stages.add_argument("--time-limit-ms", type=int, default=20000)
    stages.add_argument("--top", type=int, default=40)
    args = parser.parse_args()
    probes = {"bounds": _bounds, "split": _split, "gathers": _gathers, "quick": _quick}
    probes.get(args.probe, _stages)(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
