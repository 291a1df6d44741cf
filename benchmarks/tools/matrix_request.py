"""A request with a 2,000-location matrix: peak memory, stage times, and the event loop.

Memory: each row is a fresh subprocess running the service's own path on one raw body (parse
and validate, ``mapping.to_problem`` with the numpy checks and, for a matrix-only request, the
MDS embedding, then the fast-path solve with the shipped model): ``ru_maxrss`` minus the RSS
after a warm-up solve, against the size of the JSON body and of the float64 matrix itself.

Event loop: a real server (uvicorn, shipped model) takes back-to-back matrix requests from two
client threads while a third asks /healthz every 20 ms, for each form of the body (JSON rows,
gzip, base64) and with the parse in a worker thread (``GNPN_PARSE_PROCESSES=0``), in the
parse process with ``to_problem`` on a worker thread of the server
(``request_body.PROBLEM_IN_PARSE_PROCESS = False``), or with both in the parse process (the
default), all in one run so that the rows share the machine's load.

    .venv/bin/python benchmarks/tools/matrix_request.py   # writes matrix-request.md
"""

from __future__ import annotations

import base64
import gzip
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np
from loop_latency import probe_while_posting, served
from provenance import REPO, header, write

MIB = 1024 * 1024
LOOP_DURATION_S = 20.0


def matrix_body(
    locations: int, tasks: int, robots: int, coordinates: bool, base64_matrix: bool = False
) -> bytes:
    """Uniform points given as their Euclidean matrix (2 decimals, as a routing engine would
    send them), as JSON rows or as ``distances_base64`` (little-endian float64, row-major);
    tasks at locations 1.., robots at location 0."""
    rng = np.random.default_rng(locations)
    points = rng.random((locations, 2)) * 1000.0
    delta = points[:, None, :] - points[None, :, :]
    matrix = np.round(np.hypot(delta[..., 0], delta[..., 1]), 2)
    spots = 1 + rng.integers(0, locations - 1, size=tasks)
    body = {
        "robots": [{"id": f"r{j}", "depot_index": 0} for j in range(robots)],
        "tasks": [{"id": f"t{i}", "location_index": int(s)} for i, s in enumerate(spots)],
        "matrices": (
            {"distances_base64": base64.b64encode(matrix.astype("<f8").tobytes()).decode()}
            if base64_matrix
            else {"distances": matrix.tolist()}
        ),
    }
    if coordinates:
        for robot in body["robots"]:
            robot["depot"] = points[0].tolist()
        for task, spot in zip(body["tasks"], spots, strict=True):
            task["location"] = points[int(spot)].tolist()
    return json.dumps(body).encode()


def _rss() -> int:
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[1]) * resource.getpagesize()


def measure(
    locations: int, tasks: int, robots: int, coordinates: bool, base64_matrix: bool = False
) -> dict[str, float]:
    """In the child: the service's path on one body, timed per stage."""
    from service.api.mapping import to_problem
    from service.api.request_body import parse_allocate_request
    from service.api.settings import ApiSettings
    from service.api.solve_service import load_default_solver
    from service.core.problem import Problem
    from service.solver import SolveOptions

    solver = load_default_solver(ApiSettings(solve_concurrency=1))
    rng = np.random.default_rng(0)
    solver.solve(Problem(rng.random((3, 2)), rng.random((20, 2))), SolveOptions())
    raw = matrix_body(locations, tasks, robots, coordinates, base64_matrix)
    idle = _rss()
    began = time.perf_counter()
    request = parse_allocate_request(raw)
    parsed = time.perf_counter()
    problem = to_problem(request)
    mapped = time.perf_counter()
    result = solver.solve(problem, SolveOptions())
    solved = time.perf_counter()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return {
        "body_mib": len(raw) / MIB,
        "matrix_mib": locations * locations * 8 / MIB,
        "above_idle_mib": (peak - idle) / MIB,
        "parse_s": parsed - began,
        "to_problem_s": mapped - parsed,
        "solve_s": solved - mapped,
        "makespan": result.makespan,
    }


def run_child(
    locations: int, tasks: int, robots: int, coordinates: bool, base64_matrix: bool
) -> dict[str, float]:
    code = (
        "import json, matrix_request as m; print(json.dumps(m.measure("
        f"{locations}, {tasks}, {robots}, {coordinates}, {base64_matrix})))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO,
        env={"PYTHONPATH": str(REPO / "benchmarks" / "tools"), "PATH": "/usr/bin"},
        capture_output=True,
        text=True,
        check=True,
    )
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def loop_latency(
    body: bytes,
    headers: dict[str, str],
    parse_processes: int | None,
    posters: int = 2,
    problem_in_parse_process: bool = True,
) -> dict[str, float]:
    # Routing isolated as shipped: in-process LKH holds the GIL for each tour (tens of ms at
    # 100 tasks a robot), which would stall /healthz whatever the parse does.
    settings = {"max_body_bytes": str(64 * MIB), "isolate_routing": "true"}
    if parse_processes is not None:
        settings["parse_processes"] = str(parse_processes)
    setup = "" if problem_in_parse_process else "request_body.PROBLEM_IN_PARSE_PROCESS = False"
    with served(setup, **settings) as url:
        return probe_while_posting(url, body, LOOP_DURATION_S, 200, headers, posters)


def main() -> int:
    lines = header(
        "A request with a large travel-cost matrix",
        ".venv/bin/python benchmarks/tools/matrix_request.py",
    )
    lines += [
        "One fresh process per row: parse + validate the raw body, `to_problem` (decoding a "
        "base64 matrix, numpy checks; MDS for a matrix-only request), fast-path solve with the "
        "shipped model. Peak RSS above the idle pipeline.",
        "",
        "| locations | tasks x robots | coordinates | matrix as | body MiB | float64 matrix MiB | "
        "peak above idle MiB | parse s | to_problem s | solve s |",
        "|---:|---|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for locations, tasks, robots, coordinates, encoded in (
        (500, 1000, 10, True, False),
        (2000, 1000, 10, True, False),
        (2000, 1000, 10, False, False),
        (2000, 1000, 10, False, True),
        (2000, 5000, 50, False, False),
    ):
        row = run_child(locations, tasks, robots, coordinates, encoded)
        lines.append(
            f"| {locations} | {tasks} x {robots} | {'yes' if coordinates else 'no (MDS)'} | "
            f"{'base64' if encoded else 'JSON rows'} | "
            f"{row['body_mib']:.1f} | {row['matrix_mib']:.1f} | {row['above_idle_mib']:.0f} | "
            f"{row['parse_s']:.2f} | {row['to_problem_s']:.2f} | {row['solve_s']:.2f} |"
        )
        print(lines[-1], flush=True)
    rows_body = matrix_body(2000, 1000, 10, coordinates=False)
    base64_body = matrix_body(2000, 1000, 10, coordinates=False, base64_matrix=True)
    gzip_body = gzip.compress(rows_body, compresslevel=6)
    plain = {"content-type": "application/json"}
    gzipped = {**plain, "content-encoding": "gzip"}
    lines += [
        "",
        f"/healthz every 20 ms for {LOOP_DURATION_S:.0f} s while two clients post the 2,000-"
        "location matrix-only request back to back, in each form; answered 200 each time. "
        "Shipped settings (routing isolated, one solve at a time, body limit raised to 64 MiB) "
        "but `parse_processes=0` in the rows so marked: it parses on a worker thread of the "
        "server (the way before parse processes); the default (1) parses bodies over 1 MiB in "
        "a parse process, which also builds the problem (`to_problem`: numpy checks, MDS) and "
        "sends it back; the rows marked `to_problem on a server thread` turn that off "
        "(`request_body.PROBLEM_IN_PARSE_PROCESS = False`, the way before).",
        "",
        "| body | body MiB | parsed | requests answered | /healthz probes | p50 ms | p99 ms | "
        "max ms |",
        "|---|---:|---|---:|---:|---:|---:|---:|",
    ]
    for label, body, headers, processes, in_process in (
        ("none: /healthz alone (this machine's noise floor)", None, plain, None, True),
        ("JSON rows", rows_body, plain, 0, True),
        ("JSON rows", rows_body, plain, None, False),
        ("JSON rows", rows_body, plain, None, True),
        ("JSON rows, Content-Encoding: gzip", gzip_body, gzipped, None, False),
        ("JSON rows, Content-Encoding: gzip", gzip_body, gzipped, None, True),
        ("distances_base64", base64_body, plain, 0, True),
        ("distances_base64", base64_body, plain, None, False),
        ("distances_base64", base64_body, plain, None, True),
    ):
        posters = 0 if body is None else 2
        loop = loop_latency(body or b"", headers, processes, posters, in_process)
        size = "-" if body is None else f"{len(body) / MIB:.1f}"
        where = (
            "-"
            if body is None
            else "worker thread (parse_processes=0)"
            if processes == 0
            else "parse process, to_problem on a server thread"
            if not in_process
            else "parse process, problem built there too"
        )
        lines.append(
            f"| {label} | {size} | {where} | {loop['bodies']:.0f} | "
            f"{loop['probes']:.0f} | {loop['p50']:.1f} | {loop['p99']:.1f} | {loop['max']:.1f} |"
        )
        print(lines[-1], flush=True)
    lines += ["", f"Load average when the table was done: {os.getloadavg()[0]:.2f}."]
    print(write("matrix-request.md", lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
