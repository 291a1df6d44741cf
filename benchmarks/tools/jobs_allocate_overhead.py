"""/allocate latency with and without the job machinery, measured paired.

Two real servers (uvicorn, the shipped model, routing in-process, one solve slot) run side by
side: one from a baseline source tree without jobs (e.g. the commit before them, unpacked with
``git archive <commit> service | tar -x -C <dir>``), one from this tree (its job
store a SQLite file in a temporary directory, its runner idle). The same /allocate request
(fast path) goes to both in pairs, in random order within each pair, so a load change on the
machine hits both alike.

    .venv/bin/python benchmarks/tools/jobs_allocate_overhead.py --baseline <dir> \
        --baseline-commit <commit>
    # writes benchmarks/results/hardening/jobs-allocate-paired.md
"""

from __future__ import annotations

import argparse
import contextlib
import json
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
from loop_latency import free_port, wait_ready
from provenance import REPO, header, write

from service.factory import DEFAULT_MODEL_PATH


@contextlib.contextmanager
def served(source: Path, data_dir: Path) -> Iterator[str]:
    port = free_port()
    code = (
        "import uvicorn; from service.api import create_app; "
        f"uvicorn.run(create_app(), host='127.0.0.1', port={port}, log_level='warning')"
    )
    env = {
        "GNPN_ISOLATE_ROUTING": "false",
        "GNPN_SOLVE_CONCURRENCY": "1",
        "GNPN_MODEL_PATH": str(DEFAULT_MODEL_PATH),
        "GNPN_DATA_DIR": str(data_dir),
        "PYTHONPATH": str(source),
        "PATH": "/usr/bin",
    }
    server = subprocess.Popen([sys.executable, "-c", code], cwd=source, env=env)
    try:
        url = f"http://127.0.0.1:{port}"
        wait_ready(url)
        yield url
    finally:
        server.terminate()
        server.wait(30)


def request_body(tasks: int, robots: int) -> bytes:
    rng = np.random.default_rng(11)
    body = {
        "robots": [{"id": f"r{j}", "depot": [0.5, 0.5]} for j in range(robots)],
        "tasks": [
            {"id": f"t{i}", "location": p} for i, p in enumerate(rng.random((tasks, 2)).tolist())
        ],
    }
    return json.dumps(body).encode()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, required=True, help="source tree without jobs")
    parser.add_argument(
        "--baseline-commit", default="unknown", help="the commit the baseline tree is from"
    )
    parser.add_argument("--pairs", type=int, default=300)
    parser.add_argument("--tasks", type=int, default=100)
    parser.add_argument("--robots", type=int, default=5)
    args = parser.parse_args()
    body = request_body(args.tasks, args.robots)
    headers = {"content-type": "application/json"}
    rng = np.random.default_rng(0)
    times: dict[str, list[float]] = {"baseline": [], "jobs": []}
    with (
        tempfile.TemporaryDirectory() as data,
        served(args.baseline.resolve(), Path(data)) as baseline,
        served(REPO, Path(data)) as jobs,
        httpx.Client(timeout=60) as client,
    ):
        urls = {"baseline": baseline, "jobs": jobs}
        # each server is what it claims to be: only this tree serves /jobs
        assert client.get(baseline + "/jobs").status_code == 404
        assert client.get(jobs + "/jobs").status_code == 200
        for name in urls:  # warm-up, not measured
            for _ in range(20):
                client.post(urls[name] + "/allocate", content=body, headers=headers)
        for _ in range(args.pairs):
            order = ["baseline", "jobs"] if rng.random() < 0.5 else ["jobs", "baseline"]
            for name in order:
                response = client.post(urls[name] + "/allocate", content=body, headers=headers)
                assert response.status_code == 200, response.text
                times[name].append(response.elapsed.total_seconds() * 1e3)
    base, new = np.array(times["baseline"]), np.array(times["jobs"])
    difference = new - base
    command = (
        "python benchmarks/tools/jobs_allocate_overhead.py --baseline <tree> "
        f"--baseline-commit {args.baseline_commit} "
        f"--pairs {args.pairs} --tasks {args.tasks} --robots {args.robots}"
    )
    lines = header("/allocate with and without jobs, paired", command)
    lines += [
        f"Baseline: commit {args.baseline_commit} (no jobs).",
        "",
        f"{args.pairs} pairs of the same fast-path request ({args.tasks} tasks, {args.robots} "
        "robots), random order within each pair; client-side round trip in ms.",
        "",
        "| server | p50 | p90 | mean |",
        "|---|---:|---:|---:|",
    ]
    for label, values in (("baseline (no jobs)", base), ("with jobs (idle runner)", new)):
        p50, p90 = np.percentile(values, [50, 90])
        lines.append(f"| {label} | {p50:.2f} | {p90:.2f} | {values.mean():.2f} |")
    low, high = np.percentile(difference, [25, 75])
    lines += [
        "",
        f"Paired difference (with jobs - baseline): median {np.median(difference):+.2f} ms, "
        f"interquartile range [{low:+.2f}, {high:+.2f}] ms.",
    ]
    path = write("jobs-allocate-paired.md", lines)
    print("\n".join(lines))
    print(f"written to {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
