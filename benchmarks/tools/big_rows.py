"""Rows beyond the benchmark's sets: the served pipeline on one huge random instance each.

    .venv/bin/python benchmarks/tools/big_rows.py [--sizes 5000x50,5000x500]
        [--time-limit-ms 60000] [--seed 0] [--json PATH]

A uniform single-depot instance per size (``random_problem`` with the seed), solved as served
(gnPN + companion + search, one core: no helper), in process, so the API's time-limit cap does
not apply; every answer goes through the benchmark's validator (``service.bench.validator``).
Prints the makespan, the wall time, the search's iterations and the validator's verdict. Timed:
noisy on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
from pathlib import Path

import numpy as np


def main() -> int:
    import torch

    from service.bench.report import model_sha256
    from service.bench.validator import check
    from service.core import random_problem
    from service.factory import build_solver
    from service.solver import SolveOptions

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="5000x50,5000x500")
    parser.add_argument("--time-limit-ms", type=int, default=60_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    solver = build_solver("gnpn", search_workers=0)
    rows = []
    print(
        f"T = {args.time_limit_ms} ms, seed {args.seed} (noisy: shared machine)\n"
        "| size | makespan | wall s | search iterations | ms per iteration | validator |\n"
        "|---|---|---|---|---|---|"
    )
    for size in args.sizes.split(","):
        n, m = (int(v) for v in size.split("x"))
        problem = random_problem(np.random.default_rng(args.seed), n, m)
        began = time.perf_counter()
        result = solver.solve(problem, SolveOptions(time_limit_ms=args.time_limit_ms, seed=0))
        wall = time.perf_counter() - began
        verdict = check(problem, result.solution, lengths=result.lengths.tolist())
        stats = result.search_stats
        iterations = stats.iterations if stats else 0
        per = (stats.seconds_per_iteration or 0.0) * 1e3 if stats else 0.0
        row = {
            "size": size,
            "makespan": result.makespan,
            "wall_s": wall,
            "iterations": iterations,
            "ms_per_iteration": per,
            "valid": verdict.passed,
        }
        rows.append(row)
        outcome = (
            "passed" if verdict.passed else "FAILED: " + "; ".join(map(str, verdict.violations))
        )
        print(
            f"| ({n}, {m}) | {result.makespan:.4f} | {wall:.1f} | {iterations} | {per:.0f} | "
            f"{outcome} |",
            flush=True,
        )
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    print(f"commit {commit[:12]}, model sha256 {model_sha256()}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "time_limit_ms": args.time_limit_ms,
            "seed": args.seed,
            "commit": commit,
            "model_sha256": model_sha256(),
            "rows": rows,
        }
        args.json.write_text(json.dumps(payload, indent=1) + "\n")
    return 0 if all(r["valid"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
