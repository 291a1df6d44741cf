"""What the load inputs cost in latency: the release's code against this tree's, paired.

    .venv/bin/python benchmarks/tools/load_inputs_latency.py [--release-rev REV] [--rounds 4]

The release is the source tree at ``--release-rev`` (default ``main``), taken with ``git
archive`` into a temporary directory and run with this venv (its ``service`` package first on
the path); this tree is the working copy. Each round runs one worker process per tree, in
alternating order, on the same seeded instances and the same shipped model
(``model_store/gnpn`` of each tree), one torch thread as served, so that the machine's drift
falls on both alike. A worker measures

* the network's forward pass at (1000, 10), as served (the batch built with the fleet columns
  of the problem, the rounds the service runs), median over repeats on 3 instances, and
* the fast path at (100, 10) through ``build_solver("gnpn")`` (allocation, LKH routing,
  validation), p50 over repeats on 10 instances.

Targets: forward <= 20 ms; this tree's fast-path p50 at most 10 % above the release's. The
table prints each round's numbers, the medians over rounds and the load average before and
after; it is written to ``benchmarks/results/policy-loads/latency.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "benchmarks" / "results" / "policy-loads" / "latency.md"

WORKER = r"""
import json, sys, time
import numpy as np
import torch
import service
from service.core import random_problem
from service.core.normalize import normalize
from service.factory import build_solver
from service.policy.features import build_batch
from service.solver import SolveOptions

torch.set_num_threads(1)
forward_repeats, path_repeats = int(sys.argv[1]), int(sys.argv[2])
solver = build_solver("gnpn")
policy = solver.allocator
network = policy.network
fleet = bool(getattr(network.config, "fleet_inputs", False))

def timed(work, repeats):
    work()
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        work()
        times.append(time.perf_counter() - began)
    return times

forward = []
for seed in range(3):
    problem = random_problem(np.random.default_rng(9100 + seed), 1000, 10)
    graph = normalize(problem)
    batch = build_batch([graph], network.config.neighbours, [problem], fleet)
    rounds = policy.served_rounds(problem, batch)
    with torch.inference_mode():
        forward.append(float(np.median(timed(lambda: network(batch, rounds), forward_repeats))))
fast = []
for seed in range(10):
    problem = random_problem(np.random.default_rng(9200 + seed), 100, 10)
    fast += timed(lambda: solver.solve(problem, SolveOptions()), path_repeats)
print(json.dumps({
    "service": service.__file__,
    "forward_ms": float(np.median(forward)) * 1e3,
    "fast_path_p50_ms": float(np.median(fast)) * 1e3,
    "model": policy.sha256,
}))
"""


def _git(*args: str) -> str:
    return subprocess.run(
        ["git", *args], cwd=REPO, check=True, capture_output=True, text=True
    ).stdout.strip()


def _measure(tree: Path, forward_repeats: int, path_repeats: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run(
        [sys.executable, "-c", WORKER, str(forward_repeats), str(path_repeats)],
        cwd=tree,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    result = json.loads(done.stdout.strip().splitlines()[-1])
    if not result["service"].startswith(str(tree)):
        raise RuntimeError(f"the worker imported {result['service']}, not {tree}")
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--release-rev", default="main")
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--forward-repeats", type=int, default=15)
    parser.add_argument("--path-repeats", type=int, default=3)
    args = parser.parse_args()
    release = _git("rev-parse", args.release_rev)
    here = _git("rev-parse", "HEAD")
    dirty = bool(_git("status", "--porcelain", "--untracked-files=no"))
    rows, loads = [], [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory() as scratch:
        tree = Path(scratch) / "release"
        tree.mkdir()
        archive = subprocess.run(
            ["git", "archive", release], cwd=REPO, check=True, capture_output=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
        for index in range(args.rounds):
            order = [("release", tree), ("new", REPO)]
            if index % 2:
                order.reverse()
            measured = {
                name: _measure(root, args.forward_repeats, args.path_repeats)
                for name, root in order
            }
            rows.append(measured)
            loads.append(os.getloadavg()[0])
            print(f"round {index + 1}: {json.dumps(measured)}", file=sys.stderr)

    def median(name: str, key: str) -> float:
        values = sorted(row[name][key] for row in rows)
        middle = len(values) // 2
        return values[middle] if len(values) % 2 else (values[middle - 1] + values[middle]) / 2

    lines = [
        "# Latency of the load inputs: release vs this tree, paired",
        "",
        f"`.venv/bin/python benchmarks/tools/load_inputs_latency.py --release-rev "
        f"{args.release_rev} --rounds {args.rounds}`",
        "",
        f"- release: {release}; new: {here}{' (dirty)' if dirty else ''}",
        f"- model sha256: {rows[0]['new']['model']} (both trees)",
        f"- machine: {os.cpu_count()} cores, load average (1 min) per round boundary: "
        + ", ".join(f"{value:.2f}" for value in loads),
        "- one torch thread; forward: median of 3 instances x "
        f"{args.forward_repeats} repeats; fast path: p50 of 10 instances x {args.path_repeats}",
        "",
        "| round | forward (1000, 10) release ms | new ms | fast path p50 (100, 10) release ms "
        "| new ms | new / release |",
        "|---|---|---|---|---|---|",
    ]
    for index, row in enumerate(rows):
        a, b = row["release"], row["new"]
        lines.append(
            f"| {index + 1} | {a['forward_ms']:.2f} | {b['forward_ms']:.2f} | "
            f"{a['fast_path_p50_ms']:.2f} | {b['fast_path_p50_ms']:.2f} | "
            f"{b['fast_path_p50_ms'] / a['fast_path_p50_ms']:.3f} |"
        )
    fast_a, fast_b = median("release", "fast_path_p50_ms"), median("new", "fast_path_p50_ms")
    lines.append(
        f"| median | {median('release', 'forward_ms'):.2f} | {median('new', 'forward_ms'):.2f} "
        f"| {fast_a:.2f} | {fast_b:.2f} | {fast_b / fast_a:.3f} |"
    )
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
