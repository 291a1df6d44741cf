"""Paired measurement of source trees: the served pipeline of each tree on the same instances,
back to back, under the same load.

    .venv/bin/python benchmarks/tools/tree_pairs.py --set uniform-2000x20 --instances 4 \
        [--first 0] [--time-limit-ms 20000] [--json PATH] BEFORE AFTER

Each TREE (a checkout of the repository, e.g. a ``git worktree`` of the branch before a
change) runs in a worker process of its own (this interpreter, the tree first on
``sys.path``), gnPN + companion + search as served on one core (no helper), seed 0. Each
instance goes to every tree in turn, alternating which goes first, so a drift in the
machine's load hits both alike. Every answer goes through the benchmark's validator. Prints
per instance the certified bound (``service/bench/bounds.py``, cached), each tree's makespan,
search iterations and seconds past the budget, the paired difference (last tree against the
first), then the means, the wins and the load average. Timed: noisy on a shared machine; the
paired difference is what to read.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

WORKER = r"""
import json, sys, time
import numpy as np, torch
torch.set_num_threads(1)
from service.bench.instances import select_sets
from service.bench.validator import check
from service.factory import build_solver
from service.solver import SolveOptions

solver = build_solver("gnpn", search_workers=0)
sets = {}
warm = False
for line in sys.stdin:
    job = json.loads(line)
    key = (job["set"], job["count"])
    if key not in sets:
        sets[key] = select_sets(job["set"], job["count"])[0].problems()
    problem = sets[key][job["index"]]
    if not warm:  # lazy initialisation out of the timings
        solver.solve(problem, SolveOptions(time_limit_ms=0))
        warm = True
    began = time.perf_counter()
    result = solver.solve(problem, SolveOptions(time_limit_ms=job["time_limit_ms"], seed=0))
    wall = time.perf_counter() - began
    verdict = check(problem, result.solution, lengths=result.lengths.tolist())
    stats = result.search_stats
    print(json.dumps({
        "makespan": result.makespan,
        "iterations": stats.iterations if stats else 0,
        "late_s": wall - job["time_limit_ms"] / 1000.0,
        "valid": verdict.passed,
    }), flush=True)
"""


def _commit(tree: Path) -> str:
    done = subprocess.run(
        ["git", "-C", str(tree), "rev-parse", "HEAD"], capture_output=True, text=True, check=False
    )
    return done.stdout.strip()


def main() -> int:
    from service.bench.bounds import BoundCache
    from service.bench.instances import select_sets
    from service.bench.report import model_sha256

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", required=True)
    parser.add_argument("--instances", type=int, default=4)
    parser.add_argument("--first", type=int, default=0, help="index of the first instance")
    parser.add_argument("--time-limit-ms", type=int, default=None)
    parser.add_argument("--cache", type=Path, default=Path("benchmarks/results/bounds/bounds.json"))
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("trees", nargs="+", type=Path)
    args = parser.parse_args()
    count = args.first + args.instances
    bench_set = select_sets(args.set, count)[0]
    limit = args.time_limit_ms or bench_set.time_limit_ms
    problems = bench_set.problems()
    trees = [tree.resolve() for tree in args.trees]
    workers = []
    for tree in trees:
        env = {**os.environ, "PYTHONPATH": str(tree)}
        workers.append(
            subprocess.Popen(
                [sys.executable, "-c", WORKER],
                cwd=tree,
                env=env,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
            )
        )
    cache = BoundCache(args.cache)
    names = [f"{tree.name}@{_commit(tree)[:12]}" for tree in trees]
    load_before = os.getloadavg()
    print(
        f"{bench_set.name}, T = {limit} ms, trees {', '.join(names)}; load average "
        f"{load_before[0]:.1f} at the start (noisy: shared machine)"
    )
    print(
        "| instance | bound | "
        + " | ".join(f"{n} makespan (iterations, s late)" for n in names)
        + " | last − first |"
    )
    print("|---|---|" + "---|" * len(names) + "---|")
    rows = []
    try:
        for index in range(args.first, count):
            job = {"set": args.set, "count": count, "index": index, "time_limit_ms": limit}
            turn = range(len(trees)) if index % 2 == 0 else reversed(range(len(trees)))
            found: dict[int, dict] = {}
            for k in turn:
                worker = workers[k]
                assert worker.stdin is not None and worker.stdout is not None
                worker.stdin.write(json.dumps(job) + "\n")
                worker.stdin.flush()
                found[k] = json.loads(worker.stdout.readline())
            bound = cache.get(problems[index])
            cache.save()
            lower = bound.makespan if bound else float("nan")
            results = [found[k] for k in range(len(trees))]
            difference = results[-1]["makespan"] / results[0]["makespan"] - 1.0
            rows.append(
                {"instance": index, "bound": lower, "results": results, "difference": difference}
            )
            cells = " | ".join(
                f"{r['makespan']:.4f} ({r['iterations']}, {r['late_s']:+.2f})"
                + ("" if r["valid"] else " INVALID")
                for r in results
            )
            print(f"| {index} | {lower:.4f} | {cells} | {difference * 100:+.2f}% |", flush=True)
    finally:
        for worker in workers:
            if worker.stdin is not None:
                worker.stdin.close()
            worker.wait()
    means = [float(np.mean([r["results"][k]["makespan"] for r in rows])) for k in range(len(trees))]
    differences = [r["difference"] for r in rows]
    wins = sum(1 for d in differences if d < 0)
    mean_bound = float(np.mean([r["bound"] for r in rows]))
    load_after = os.getloadavg()
    print(
        f"| mean | {mean_bound:.4f} | "
        + " | ".join(f"{v:.4f} ({(v / mean_bound - 1) * 100:+.1f}% to bound)" for v in means)
        + f" | {np.mean(differences) * 100:+.2f}% (last better on {wins} of {len(rows)}) |"
    )
    print(
        f"load average {load_before[0]:.1f} -> {load_after[0]:.1f}; model sha256 {model_sha256()}"
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "set": bench_set.name,
            "time_limit_ms": limit,
            "trees": names,
            "commits": [_commit(tree) for tree in trees],
            "model_sha256": model_sha256(),
            "load_average": [load_before[0], load_after[0]],
            "rows": rows,
            "means": means,
            "mean_bound": mean_bound,
            "mean_difference": float(np.mean(differences)),
            "last_wins": wins,
            "all_valid": all(r["valid"] for row in rows for r in row["results"]),
        }
        args.json.write_text(json.dumps(payload, indent=1) + "\n")
    return 0 if all(r["valid"] for row in rows for r in row["results"]) else 1


if __name__ == "__main__":
    raise SystemExit(main())
