"""The search's quality against its time budget at scale: the served pipeline (gnPN +
companion + search, one core, no helper process) on the first instances of a protocol set,
each solved afresh at every budget, validated, next to the instance's certified lower bound.

    .venv/bin/python benchmarks/tools/time_curve.py [--sets uniform-1000x10,uniform-2000x20]
        [--budgets-ms 1000,2000,5000,10000,30000,60000] [--instances 1] [--json PATH]

Prints one row per (set, budget): the mean makespan, its gap to the mean bound
(``service.bench.bounds``, read from ``benchmarks/results/bounds/bounds.json`` when cached
there), the search's iterations and the validator's verdict. Timed: on a shared machine the
numbers move with the load (the load average is printed).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
from pathlib import Path

import numpy as np

BOUNDS = Path(__file__).resolve().parents[1] / "results" / "bounds" / "bounds.json"


def main() -> int:
    import torch

    from service.bench.bounds import BoundCache
    from service.bench.instances import select_sets
    from service.bench.report import model_sha256
    from service.bench.validator import check
    from service.factory import build_solver
    from service.solver import SolveOptions

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", default="uniform-1000x10,uniform-2000x20")
    parser.add_argument("--budgets-ms", default="1000,2000,5000,10000,30000,60000")
    parser.add_argument("--instances", type=int, default=1)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    budgets = [int(b) for b in args.budgets_ms.split(",")]
    solver = build_solver("gnpn", search_workers=0)
    bounds = BoundCache(BOUNDS)
    load_before = os.getloadavg()[0]
    print(
        f"instances per set: {args.instances}; load average {load_before:.2f} at the start\n"
        "| set | budget | mean makespan | mean bound | gap to bound | mean iterations | "
        "validator |\n|---|---|---|---|---|---|---|"
    )
    rows = []
    for bench_set in select_sets(args.sets):
        problems = bench_set.problems()[: args.instances]
        bound = float(np.mean([bounds.get(p).makespan for p in problems]))  # type: ignore[union-attr]
        for budget in budgets:
            spans, iterations, passed = [], [], 0
            for problem in problems:
                result = solver.solve(problem, SolveOptions(time_limit_ms=budget, seed=0))
                verdict = check(problem, result.solution, lengths=result.lengths.tolist())
                passed += verdict.passed
                spans.append(result.makespan)
                stats = result.search_stats
                iterations.append(stats.iterations if stats else 0)
            mean = float(np.mean(spans))
            row = {
                "set": bench_set.name,
                "budget_ms": budget,
                "makespans": spans,
                "mean_makespan": mean,
                "mean_bound": bound,
                "iterations": iterations,
                "valid": passed == len(problems),
            }
            rows.append(row)
            print(
                f"| {bench_set.name} | {budget / 1000:g} s | {mean:.4f} | {bound:.4f} | "
                f"{(mean / bound - 1) * 100:+.1f}% | {np.mean(iterations):.0f} | "
                f"{passed}/{len(problems)} passed |",
                flush=True,
            )
    bounds.save()
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    load_after = os.getloadavg()[0]
    print(
        f"load average {load_after:.2f} at the end; commit {commit[:12]}, "
        f"model sha256 {model_sha256()}"
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "commit": commit,
            "model_sha256": model_sha256(),
            "load_average": [load_before, load_after],
            "rows": rows,
        }
        args.json.write_text(json.dumps(payload, indent=1) + "\n")
    return 0 if all(r["valid"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
