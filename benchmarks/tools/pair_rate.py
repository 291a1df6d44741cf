"""The speed of the shipment paths in CPU time, several source trees side by side in one run.

    .venv/bin/python benchmarks/tools/pair_rate.py [COUNT] [ITERATIONS] [SIZES] [TREE ...]

On seeded shipment families (``core.generators.random_shipments``: uniform and clustered
pairs, capacities 1, 3 and unlimited; SIZES ``50x5,100x10`` by default, COUNT instances each,
default 2), for each source TREE (a checkout of the repository; default: this one) and each
instance, in turn (so that every tree runs under the same load on a shared machine):

* the fast path (``time_limit_ms = 0``): the median CPU milliseconds (``time.process_time``)
  of three solves after a warm-up, and its makespan;
* the search at ITERATIONS ruin-and-recreate iterations (default 50; ``max_iterations``, so the
  answer does not depend on the machine's speed): its makespan, and the iterations per CPU
  second (ITERATIONS over the CPU time of that solve less that of the same solve at 0
  iterations, which does the descent from the starts only);
* the search at ``time_limit_ms = 1000``: its makespan and iterations (wall-clock bound:
  comparable within one run only).

One row per tree and size: the means over the instances. Each tree runs in a worker process of
its own (``python -c`` with the tree first on ``sys.path``) that reads one instance per line.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

FAMILIES = [
    (layout, capacity)
    for layout in ("uniform", "clustered")
    for capacity in (1.0, 3.0, float("inf"))
]

WORKER = r"""
import json, statistics, sys, time
import numpy as np
from service.core.generators import random_shipments
from service.factory import build_solver
from service.solver import SolveOptions

solver = build_solver("gnpn")
for line in sys.stdin:
    job = json.loads(line)
    rng = np.random.default_rng(job["seed"])
    problem = random_shipments(
        rng, job["shipments"], job["robots"], job["capacity"], layout=job["layout"]
    )
    solver.solve(problem, SolveOptions())
    fast_cpu = []
    for _ in range(3):
        began = time.process_time()
        fast = solver.solve(problem, SolveOptions())
        fast_cpu.append(time.process_time() - began)
    cpu = {}
    results = {}
    for iterations in (0, job["iterations"]):
        began = time.process_time()
        options = SolveOptions(time_limit_ms=600_000, max_iterations=iterations)
        results[iterations] = solver.solve(problem, options)
        cpu[iterations] = time.process_time() - began
    timed = solver.solve(problem, SolveOptions(time_limit_ms=1000))
    searched = cpu[job["iterations"]] - cpu[0]
    print(json.dumps({
        "fast_ms": 1000 * statistics.median(fast_cpu),
        "fast_makespan": float(fast.durations.max()),
        "fixed_makespan": float(results[job["iterations"]].durations.max()),
        "rate": job["iterations"] / searched if searched > 0 else float("inf"),
        "timed_makespan": float(timed.durations.max()),
        "timed_iterations": timed.search_stats.iterations if timed.search_stats else 0,
    }), flush=True)
"""


def main() -> int:
    args = sys.argv[1:]
    count = int(args[0]) if len(args) > 0 else 2
    iterations = int(args[1]) if len(args) > 1 else 50
    sizes = [
        tuple(int(v) for v in size.split("x"))
        for size in (args[2] if len(args) > 2 else "50x5,100x10").split(",")
    ]
    trees = [Path(t).resolve() for t in args[3:]] or [Path(__file__).resolve().parents[2]]
    workers = []
    for tree in trees:
        env = {**os.environ, "PYTHONPATH": str(tree)}
        workers.append(
            subprocess.Popen(
                [sys.executable, "-c", WORKER],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
                cwd=tree,
                env=env,
            )
        )
    print(
        f"| tree | size | fast CPU ms | fast makespan | iterations / CPU s | "
        f"makespan at {iterations} it. | makespan at 1 s | iterations at 1 s |"
    )
    print("|---|---|---|---|---|---|---|---|")
    try:
        for shipments, robots in sizes:
            rows: list[list[dict[str, float]]] = [[] for _ in trees]
            for layout, capacity in FAMILIES:
                for seed in range(count):
                    job = {
                        "seed": 1000 + seed,
                        "shipments": shipments,
                        "robots": robots,
                        "capacity": capacity,
                        "layout": layout,
                        "iterations": iterations,
                    }
                    for k, worker in enumerate(workers):
                        assert worker.stdin is not None and worker.stdout is not None
                        worker.stdin.write(json.dumps(job) + "\n")
                        worker.stdin.flush()
                        rows[k].append(json.loads(worker.stdout.readline()))
            for tree, results in zip(trees, rows):

                def mean(key: str, results: list[dict[str, float]] = results) -> float:
                    return statistics.fmean(r[key] for r in results)

                print(
                    f"| {tree.name} | {shipments}x{robots} | {mean('fast_ms'):.0f} | "
                    f"{mean('fast_makespan'):.4f} | {mean('rate'):.1f} | "
                    f"{mean('fixed_makespan'):.4f} | {mean('timed_makespan'):.4f} | "
                    f"{mean('timed_iterations'):.1f} |",
                    flush=True,
                )
    finally:
        for worker in workers:
            assert worker.stdin is not None
            worker.stdin.close()
            worker.wait()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
