"""The learned allocator on the sets a fleet sends: this tree against the release, paired.

    .venv/bin/python benchmarks/tools/policy_targets.py --release-rev REV [--instances 200]
        [--plain-instances 200] [--jobs 2] [--sets A,B,...] [--out FILE]

The release is the source tree at ``--release-rev`` (its code and its ``model_store/gnpn``),
taken with ``git archive`` into a temporary directory and run with this venv (its ``service``
package first on the path); this tree is the working copy. The same worker runs in both, on
the first ``--instances`` instances of each set (default 200, the protocol's count; the
benchmark's own seeds), on the fast path (no search: no number here depends on the machine's
speed, and timings are not reported):

* ``alone``: the policy's repaired proposals alone (companion off, insertion construction
  off: what ``GNPN_COMPANION=false`` serves),
* ``served``: the fast path as served (``build_solver("gnpn")``), and which allocator's plan
  was the answer (``allocated_by``),
* ``baseline`` (this tree only): the sweep / nearest-depot allocation through the same
  pipeline (repaired, no insertion).

Sets: the 12 constrained sets and the 4 warehouse / one-way sets. Targets: alone <= 0.97 x
baseline on each, served better than the release's on at least 10 of the 16. Then, on the
first ``--plain-instances`` instances of every plain protocol, fleet and large set (the paper's
problem), whether the two trees' greedy allocations are equal: equal allocations are equal
rows. The table (markdown) goes to stdout and to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
SETS = "constrained,warehouse-100x5,warehouse-200x10,warehouse-oneway-100x5,warehouse-oneway-200x10"

WORKER = r"""
import hashlib, json, sys
from collections import Counter
import torch
from service.bench.instances import select_sets
from service.factory import DEFAULT_MODEL_PATH, build_solver
from service.policy.checkpoint import load_policy
from service.solver import SolveOptions

torch.set_num_threads(1)
names, count, plain_names, plain_count, baseline = sys.argv[1:6]
count, plain_count, baseline = int(count), int(plain_count), baseline == "1"
policy = load_policy(DEFAULT_MODEL_PATH, threads=1)
out = {"model": policy.version, "sha256": policy.sha256, "sets": {}, "plain": {}}
alone = build_solver(policy, refine=False, companion=False, construction=False)
served = build_solver(policy, refine=False)
for bench_set in (select_sets(names) if names else []):
    problems = bench_set.problems()[:count]
    row = {"alone": [], "served": [], "allocated_by": Counter(), "baseline": []}
    if baseline:
        name = "nearest-depot" if bench_set.group == "matrix" else "baseline"
        reference = build_solver(name, refine=False, construction=False)
    for problem in problems:
        row["alone"].append(alone.solve(problem, SolveOptions()).makespan)
        result = served.solve(problem, SolveOptions())
        row["served"].append(result.makespan)
        row["allocated_by"][result.allocated_by] += 1
        if baseline:
            row["baseline"].append(reference.solve(problem, SolveOptions()).makespan)
    out["sets"][bench_set.name] = row
for bench_set in (select_sets(plain_names) if plain_names else []):
    problems = bench_set.problems()[:plain_count]
    out["plain"][bench_set.name] = {
        "hashes": [
            hashlib.sha256(policy.propose(p, 0, 0)[0].tobytes()).hexdigest() for p in problems
        ],
        "served": [served.solve(p, SolveOptions()).makespan for p in problems],
    }
print(json.dumps(out))
"""


def _git(*args: str) -> str:
    done = subprocess.run(
        ["git", "-C", str(REPO), *args], capture_output=True, text=True, check=True
    )
    return done.stdout.strip()


def _release_tree(rev: str, into: Path) -> Path:
    archive = subprocess.run(
        ["git", "-C", str(REPO), "archive", rev, "service", "model_store/gnpn"],
        check=True,
        capture_output=True,
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def _run(tree: Path, names: str, count: int, plain: str, plain_count: int, baseline: bool):
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"}
    args = [sys.executable, "-c", WORKER, names, str(count), plain, str(plain_count)]
    done = subprocess.run(
        [*args, "1" if baseline else "0"],
        cwd=tree,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def _merge(parts: list[dict]) -> dict:
    merged = {"model": parts[0]["model"], "sha256": parts[0]["sha256"], "sets": {}, "plain": {}}
    for part in parts:
        merged["sets"].update(part["sets"])
        merged["plain"].update(part["plain"])
    return merged


def _measure(tree: Path, names: list[str], plain: list[str], args, baseline: bool) -> dict:
    """One worker per job, the fleet sets and the plain sets each dealt round-robin."""
    jobs = max(1, args.jobs)
    shares = [",".join(names[k::jobs]) for k in range(jobs)]
    plain_shares = [",".join(plain[k::jobs]) for k in range(jobs)]
    with ThreadPoolExecutor(jobs) as pool:
        futures = [
            pool.submit(
                _run,
                tree,
                share,
                args.instances,
                plain_share,
                args.plain_instances,
                baseline,
            )
            for share, plain_share in zip(shares, plain_shares)
        ]
        return _merge([f.result() for f in futures])


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--release-rev", required=True)
    parser.add_argument("--instances", type=int, default=200)
    parser.add_argument("--plain-instances", type=int, default=200)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--sets", default=SETS, help="a comma list, or none (plain sets only)")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    sys.path.insert(0, str(REPO))
    from service.bench.instances import select_sets

    names = [] if args.sets == "none" else [s.name for s in select_sets(args.sets)]
    plain = [s.name for s in select_sets("protocol,fleets,large")] if args.plain_instances else []
    commit = _git("rev-parse", "--short=12", "HEAD")
    dirty = bool(_git("status", "--porcelain", "service", "model_store/gnpn"))
    release = _git("rev-parse", "--short=12", args.release_rev)
    began = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    with tempfile.TemporaryDirectory() as scratch:
        old = _measure(_release_tree(args.release_rev, Path(scratch)), names, plain, args, False)
        new = _measure(REPO, names, plain, args, True)
    lines = [
        f"`benchmarks/tools/policy_targets.py --release-rev {args.release_rev} --instances "
        f"{args.instances} --plain-instances {args.plain_instances}` at commit {commit}"
        f"{' (uncommitted changes)' if dirty else ''}, {began}",
        "",
        f"this tree: model {new['model']}, sha256 {new['sha256']}",
        f"release {release}: model {old['model']}, sha256 {old['sha256']}",
        "",
        "Mean makespan on the fast path, first "
        f"{args.instances} instances of each set. alone: the policy's repaired proposals, "
        "no companion, no insertion (GNPN_COMPANION=false); served: the fast path as served; "
        "baseline: the repaired sweep (nearest depot on the aisle maps).",
        "",
        "| set | baseline | release alone | alone | alone / baseline (<= 0.97) "
        "| release served | served | served change | served: allocated_by |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    met, better = 0, 0
    if not names:
        lines = lines[:5]  # no fleet sets: the plain table alone
    for name in names:
        row, before = new["sets"][name], old["sets"][name]
        base = float(np.mean(row["baseline"]))
        ours, theirs = float(np.mean(row["alone"])), float(np.mean(before["alone"]))
        served, served_before = float(np.mean(row["served"])), float(np.mean(before["served"]))
        ratio = ours / base
        met += ratio <= 0.97
        better += served < served_before
        winners = ", ".join(f"{k} {v}" for k, v in sorted(row["allocated_by"].items()))
        lines.append(
            f"| {name} | {base:.4f} | {theirs:.4f} | {ours:.4f} | {ratio:.3f} "
            f"{'✓' if ratio <= 0.97 else '✗'} | {served_before:.4f} | {served:.4f} | "
            f"{served / served_before - 1:+.2%} | {winners} |"
        )
    if names:
        lines += [
            "",
            f"alone <= 0.97 x baseline on {met} of {len(names)} sets; served better than the "
            f"release's on {better} of {len(names)}.",
        ]
    if new["plain"]:
        lines += [
            "",
            "The paper's problem (plain protocol, fleet and large sets): the fast path as served.",
            "",
            "| plain set | instances | greedy allocations equal to the release's "
            "| release served | served | change |",
            "|---|---|---|---|---|---|",
        ]
        for name, row in new["plain"].items():
            before = old["plain"][name]
            same = sum(a == b for a, b in zip(row["hashes"], before["hashes"]))
            ours, theirs = float(np.mean(row["served"])), float(np.mean(before["served"]))
            lines.append(
                f"| {name} | {len(row['hashes'])} | {same} | {theirs:.4f} | {ours:.4f} "
                f"| {ours / theirs - 1:+.2%} |"
            )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
