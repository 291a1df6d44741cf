"""Paired measurement of one search lever: the served pipeline (gnPN + companion + refine) with
the search's defaults and with one parameter changed, back to back on the same instances.

    .venv/bin/python benchmarks/tools/lever_pairs.py --set uniform-500x10 --instances 4 \
        --lever split_start=true [--time-limit-ms 5000] [--json PATH]

Each instance is solved by both variants, alternating which goes first (so a drift in the
machine's load hits both alike), on one core (no helper search), seed 0. Prints per instance
both makespans, the paired difference and the search iterations, then the means, the mean of
the paired differences, the wins and each instance's certified lower bound
(``service/bench/bounds.py``). Timed: on a shared machine the numbers are noisy; the paired
difference is what to read.
"""

from __future__ import annotations

import argparse
import json
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np


def _value(text: str) -> bool | int | float:
    lowered = text.lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    try:
        return int(text)
    except ValueError:
        return float(text)


def main() -> int:
    import torch

    from service.bench.bounds import BoundCache
    from service.bench.instances import select_sets
    from service.bench.report import model_sha256
    from service.factory import build_solver
    from service.search.params import SearchParams
    from service.solve_params import SolveParams
    from service.solver import SolveOptions

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", required=True)
    parser.add_argument("--instances", type=int, default=4)
    parser.add_argument("--first", type=int, default=0, help="index of the first instance")
    parser.add_argument(
        "--lever", required=True, help="search parameter=value, e.g. split_start=true"
    )
    parser.add_argument("--time-limit-ms", type=int, default=None)
    parser.add_argument("--cache", type=Path, default=Path("benchmarks/results/bounds/bounds.json"))
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    name, _, raw = args.lever.partition("=")
    bench_set = select_sets(args.set, args.first + args.instances)[0]
    limit = args.time_limit_ms or bench_set.time_limit_ms
    base = SearchParams()
    variants = {
        "baseline": base,
        f"{name}={raw}": replace(base, **{name: _value(raw)}),
    }
    solvers = {
        key: build_solver("gnpn", params=SolveParams(search=params), search_workers=0)
        for key, params in variants.items()
    }
    problems = bench_set.problems()[args.first :]
    for solver in solvers.values():  # one untimed fast-path solve each: lazy init out of timings
        solver.solve(problems[0], SolveOptions(time_limit_ms=0))
    cache = BoundCache(args.cache)
    keys = list(variants)
    rows = []
    print(f"{bench_set.name}, T = {limit} ms, lever {args.lever} (noisy: shared machine)")
    print("| instance | bound | " + " | ".join(keys) + " | lever − baseline | iterations |")
    print("|---|---|---|---|---|---|")
    for index, problem in enumerate(problems):
        order = keys if index % 2 == 0 else keys[::-1]
        found = {}
        for key in order:
            result = solvers[key].solve(problem, SolveOptions(time_limit_ms=limit, seed=0))
            stats = result.search_stats
            found[key] = (result.makespan, stats.iterations if stats else 0)
        bound = cache.get(problem)
        cache.save()
        lower = bound.makespan if bound else float("nan")
        a, b = found[keys[0]][0], found[keys[1]][0]
        rows.append(
            {
                "instance": args.first + index,
                "bound": lower,
                "makespans": {k: found[k][0] for k in keys},
                "iterations": {k: found[k][1] for k in keys},
                "difference": b / a - 1.0,
            }
        )
        print(
            f"| {args.first + index} | {lower:.4f} | {a:.4f} | {b:.4f} | {(b / a - 1) * 100:+.2f}% "
            f"| {found[keys[0]][1]} / {found[keys[1]][1]} |",
            flush=True,
        )
    means = {k: float(np.mean([r["makespans"][k] for r in rows])) for k in keys}
    differences = [r["difference"] for r in rows]
    wins = sum(1 for d in differences if d < 0)
    print(
        f"| mean | {np.mean([r['bound'] for r in rows]):.4f} | {means[keys[0]]:.4f} | "
        f"{means[keys[1]]:.4f} | {np.mean(differences) * 100:+.2f}% (lever better on {wins} of "
        f"{len(rows)}) | |"
    )
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    dirty = bool(
        subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=False,
        ).stdout.strip()
    )
    print(
        f"commit {commit[:12]}{' (uncommitted changes)' if dirty else ''}, "
        f"model sha256 {model_sha256()}"
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps(
                {
                    "set": bench_set.name,
                    "time_limit_ms": limit,
                    "lever": args.lever,
                    "commit": commit,
                    "uncommitted_changes": dirty,
                    "model_sha256": model_sha256(),
                    "rows": rows,
                    "means": means,
                    "mean_difference": float(np.mean(differences)),
                    "lever_wins": wins,
                },
                indent=1,
            )
            + "\n"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
