"""Peak memory of one request at the caps (5000 tasks, 500 robots), above the idle service.

Each measurement is a fresh subprocess: it loads the service's pipeline (shipped model, LKH in
an isolated worker, default settings), solves a tiny warm-up problem, reads its RSS (idle),
solves one request at the caps and reports ``ru_maxrss`` (peak) minus the idle RSS. The decoder
scores each instance with one (T, d) x (d, M) product, so nothing grows as tasks x robots x d.

    .venv/bin/python benchmarks/tools/request_memory.py   # writes request-memory.md
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys

import numpy as np
from provenance import header, write

MIB = 1024 * 1024


def _rss_bytes() -> int:
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[1]) * resource.getpagesize()


def measure(tasks: int, robots: int) -> dict[str, float]:
    """Runs in the child: idle RSS, peak RSS and the allocation's digest."""
    from service.api.settings import ApiSettings
    from service.api.solve_service import load_default_solver
    from service.core.problem import Problem
    from service.solver import SolveOptions

    solver = load_default_solver(ApiSettings(solve_concurrency=1))
    rng = np.random.default_rng(0)
    solver.solve(Problem(rng.random((3, 2)), rng.random((20, 2))), SolveOptions())
    idle = _rss_bytes()
    problem = Problem(rng.random((robots, 2)), rng.random((tasks, 2)))
    result = solver.solve(problem, SolveOptions())
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return {
        "idle_mib": idle / MIB,
        "peak_mib": peak / MIB,
        "above_idle_mib": (peak - idle) / MIB,
        "makespan": result.makespan,
        "total_s": result.timings_ms["total_ms"] / 1e3,
    }


def run_child(tasks: int = 5000, robots: int = 500) -> dict[str, float]:
    code = f"import json, request_memory as m; print(json.dumps(m.measure({tasks}, {robots})))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=sys.path[0]
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    rows = [
        "| run | idle RSS MiB | peak RSS MiB | peak above idle MiB | makespan | solve s |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    results = [run_child() for _ in range(2)]
    for k, r in enumerate(results, start=1):
        rows.append(
            f"| {k} | {r['idle_mib']:.0f} | {r['peak_mib']:.0f} | "
            f"{r['above_idle_mib']:.0f} | {r['makespan']:.6f} | {r['total_s']:.2f} |"
        )
        print(rows[-1], flush=True)
    same = results[0]["makespan"] == results[1]["makespan"]
    lines = header("Peak memory of one request at the caps", "benchmarks/tools/request_memory.py")
    lines += [
        "5000 uniform tasks, 500 robots each at its own depot (uniform), fast path, two fresh "
        "processes.",
        "",
    ] + rows
    worst = max(r["above_idle_mib"] for r in results)
    lines += ["", f"Same answer in both runs: {same}. Target: <= 300 MiB above idle."]
    print(write("request-memory.md", lines).read_text())
    return 0 if same and worst <= 300 else 1


if __name__ == "__main__":
    sys.exit(main())
