"""Resident memory of the isolated LKH worker over a load run, with and without recycling.

Drives ``IsolatedTourSolver(LKHSolver())`` (one worker, as the service builds it) with
``CALLS`` allocations of 5 tours x 20 random stops and samples the worker's RSS from
/proc/<pid>/statm every ``EVERY`` calls. "never recycled" is ``max_calls=None``; the other run
recycles every ``MAX_CALLS`` calls (the service's default is 2000; a smaller value here shows
several recycles within a short run).

    .venv/bin/python benchmarks/tools/worker_rss.py   # writes worker-rss.md
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np
from provenance import header, write

from service.routing.isolated import IsolatedTourSolver
from service.routing.lkh import LKHSolver

CALLS = 3000
EVERY = 500
MAX_CALLS = 1000


def rss_mib(pid: int) -> float:
    with open(f"/proc/{pid}/statm") as handle:
        return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / (1024 * 1024)


def run(max_calls: int | None) -> tuple[list[float], float, int]:
    rng = np.random.default_rng(0)
    samples = []
    began = time.perf_counter()
    with IsolatedTourSolver(LKHSolver(), timeout_s=60, max_calls=max_calls) as solver:
        solver.warm_up()
        samples.append(rss_mib(solver.worker_pids[0]))
        for call in range(1, CALLS + 1):
            solver.order_many([(rng.random(2), rng.random((20, 2))) for _ in range(5)])
            if call % EVERY == 0:
                # a recycled worker may still be starting: wait until it is ready
                solver.warm_up()
                samples.append(rss_mib(solver.worker_pids[0]))
        recycled = solver.recycled
    return samples, time.perf_counter() - began, recycled


def main() -> int:
    columns = ["start"] + [str(c) for c in range(EVERY, CALLS + 1, EVERY)]
    rows = [
        "| worker | " + " | ".join(f"RSS MiB after {c}" for c in columns) + " | recycles | s |",
        "|---|" + "---:|" * (len(columns) + 2),
    ]
    for label, max_calls in (("never recycled", None), (f"max_calls={MAX_CALLS}", MAX_CALLS)):
        samples, seconds, recycled = run(max_calls)
        rows.append(
            f"| {label} | " + " | ".join(f"{v:.1f}" for v in samples) + f" | {recycled} | "
            f"{seconds:.0f} |"
        )
        print(rows[-1], flush=True)
    lines = header("LKH worker RSS over a load run", "benchmarks/tools/worker_rss.py")
    lines += [f"{CALLS} allocations of 5 tours x 20 stops through one isolated worker.", ""]
    print(write("worker-rss.md", lines + rows).read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
