"""The certified lower bounds of a committed benchmark run's instances, and which targets they
rule out.

    .venv/bin/python benchmarks/tools/bound_table.py [--results benchmarks/results/search-large]
        [--method gnpn-served-refine] [--json PATH]

Reads the run's ``bench.json`` (the very instances each set's row solved, by index), computes
each instance's bounds with ``service/bench/bounds.py`` (cached in
``benchmarks/results/bounds/bounds.json``, so a rerun only reads them) and prints one row per
set: the row's mean makespan, the mean farthest round trip, the mean Lagrangian bound, the mean
bound (per instance the larger of the two), the gap to it, the search's target and whether the
bound rules the target out (a mean target below the mean bound cannot be met: every instance's
optimum is at least its bound).
"""

from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path

import numpy as np

from service.bench.bounds import BoundCache
from service.bench.instances import select_sets
from service.bench.report import model_sha256

#: The search's targets on the large sets: the mean makespan at or below ``factor`` times
#: today's value (from the run read), or ``None``: within 1 % of the certified bound.
TARGETS: dict[str, float | None] = {
    "uniform-500x10": 0.96,
    "uniform-1000x10": 0.94,
    "uniform-2000x20": 0.96,
    "uniform-1000x20": None,
}

DEFAULT_CACHE = Path("benchmarks/results/bounds/bounds.json")


def _commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=Path("benchmarks/results/search-large"))
    parser.add_argument("--method", default="gnpn-served-refine")
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE)
    parser.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = parser.parse_args()
    data = json.loads((args.results / "bench.json").read_text())
    rows_by_set: dict[str, dict[int, float]] = {}
    for r in data["instances"]:
        if r["method"] == args.method and r["makespan"] is not None:
            rows_by_set.setdefault(r["set"], {})[r["instance"]] = r["makespan"]
    cache = BoundCache(args.cache)
    rows = []
    for name, answers in rows_by_set.items():
        count = max(answers) + 1
        problems = select_sets(name, count)[0].problems()
        indices = sorted(answers)
        bounds = [cache.get(problems[i]) for i in indices]
        cache.save()  # after every set: an interrupted run keeps what it computed
        if any(b is None for b in bounds):
            continue
        today = float(np.mean([answers[i] for i in indices]))
        bound = float(np.mean([b.makespan for b in bounds if b is not None]))
        trip = float(np.mean([b.farthest_round_trip for b in bounds if b is not None]))
        lagrangian_values = [b.lagrangian for b in bounds if b is not None and b.lagrangian]
        lagrangian = float(np.mean(lagrangian_values)) if lagrangian_values else None
        factor = TARGETS.get(name, "none")
        if factor == "none":
            target, verdict = None, "—"
        elif factor is None:
            target = 1.01 * bound
            verdict = "met today" if today <= target else "open (the bound cannot tell)"
        else:
            assert isinstance(factor, float)
            target = factor * today
            verdict = (
                "not ruled out (target ≥ bound)"
                if target >= bound
                else "**impossible** (target < bound): becomes within 1 % of the bound"
            )
        rows.append(
            {
                "set": name,
                "instances": len(indices),
                "today": today,
                "farthest_round_trip": trip,
                "lagrangian": lagrangian,
                "bound": bound,
                "gap_to_bound": today / bound - 1.0,
                "target": target,
                "verdict": verdict,
                "mean_bound_seconds": float(np.mean([b.seconds for b in bounds if b])),
            }
        )
    print(
        f"`{args.method}` in {args.results}/bench.json (commit "
        f"{str(data['machine'].get('git_commit'))[:12]}, model sha256 {data.get('model_sha256')});"
        f" bounds at commit {_commit()[:12]}, model sha256 {model_sha256()}"
    )
    print()
    print(
        "| set | instances | today | farthest round trip | Lagrangian | bound | gap to bound "
        "| target | feasible? |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        lagrangian = "—" if row["lagrangian"] is None else f"{row['lagrangian']:.4f}"
        target = "—" if row["target"] is None else f"{row['target']:.4f}"
        print(
            f"| {row['set']} | {row['instances']} | {row['today']:.4f} | "
            f"{row['farthest_round_trip']:.4f} | {lagrangian} | {row['bound']:.4f} | "
            f"{row['gap_to_bound'] * 100:+.1f}% | {target} | {row['verdict']} |"
        )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps(
                {
                    "results": str(args.results),
                    "method": args.method,
                    "results_commit": data["machine"].get("git_commit"),
                    "results_model_sha256": data.get("model_sha256"),
                    "bounds_commit": _commit(),
                    "rows": rows,
                },
                indent=1,
            )
            + "\n"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
