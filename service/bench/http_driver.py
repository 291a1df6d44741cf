"""``gnpn bench --http URL``: drives a running service and measures what a client sees.

For each problem size and each concurrency (1 and 8 by default) it sends seeded requests in the
contract of ARCHITECTURE.md (fast path ``time_limit_ms = 0`` and refine), checks every answer
(status 200, every robot in request order, every task exactly once, lengths that match the
coordinates) and reports p50 / p99 latency and requests per second. It also times the policy's
greedy ``propose`` alone in this process, per size, when a checkpoint is there.
"""

from __future__ import annotations

import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
from tqdm import tqdm

from ..core import GnpnError, InvalidSolutionError, Problem, Solution, instance_set
from .machine import finish_machine_info, machine_info
from .report import write_json
from .runner import BenchmarkFailure

#: (n, m) -> fast-path p50 target in ms, one request at a time, end to end (issue 4).
FAST_PATH_TARGETS_MS = {(50, 5): 10.0, (100, 10): 20.0, (1000, 10): 500.0}

DEFAULT_SIZES = ((50, 5), (100, 10), (200, 10), (500, 10), (1000, 10))
DEFAULT_CONCURRENCIES = (1, 8)
DEFAULT_REFINE_MS = 1000
#: (n, m) -> target for the policy's forward pass alone, on one core (issue 3).
FORWARD_TARGETS_MS = {(1000, 10): 20.0}
#: Requests are drawn from their own seed family (45), apart from the quality sets.
_SEED_FAMILY = 45


def request_body(problem: Problem, time_limit_ms: int, seed: int = 0) -> dict:
    return {
        "robots": [
            {"id": f"r{j}", "depot": [float(x), float(y)]}
            for j, (x, y) in enumerate(problem.depots)
        ],
        "tasks": [
            {"id": f"t{i}", "location": [float(x), float(y)]}
            for i, (x, y) in enumerate(problem.tasks)
        ],
        "objective": {"makespan_weight": 0.9},
        "options": {"time_limit_ms": time_limit_ms, "seed": seed},
    }


def check_response(problem: Problem, response: httpx.Response) -> float:
    """Validate one answer against its problem; returns its makespan. Raises BenchmarkFailure."""
    if response.status_code != 200:
        raise BenchmarkFailure(f"HTTP {response.status_code}: {response.text[:300]}")
    body = response.json()
    routes = body.get("routes")
    robot_ids = [f"r{j}" for j in range(problem.num_robots)]
    if not isinstance(routes, list) or [r.get("robot_id") for r in routes] != robot_ids:
        raise BenchmarkFailure("routes must list every robot once, in request order")
    try:
        solution = Solution.from_lists(
            [[int(str(t).removeprefix("t")) for t in r["task_ids"]] for r in routes]
        )
        solution.validate(problem)
    except (InvalidSolutionError, KeyError, ValueError) as exc:
        raise BenchmarkFailure(f"invalid solution from the service: {exc}") from exc
    lengths = solution.lengths(problem)
    makespan = float(lengths.max()) if len(lengths) else 0.0
    reported = float(body.get("summary", {}).get("makespan", np.nan))
    if not abs(reported - makespan) <= 1e-6 * max(1.0, makespan):
        raise BenchmarkFailure(f"service reports makespan {reported}, routes measure {makespan}")
    return makespan


@dataclass
class LoadResult:
    mode: str
    num_tasks: int
    num_robots: int
    concurrency: int
    requests: int
    p50_ms: float
    p99_ms: float
    mean_ms: float
    requests_per_second: float
    mean_makespan: float
    server_total_ms_p50: float | None


def drive(
    url: str,
    problems: list[Problem],
    time_limit_ms: int,
    concurrency: int,
    timeout_s: float,
    on_done=None,
) -> tuple[list[float], list[float], list[float], float]:
    """Send one request per problem with ``concurrency`` in flight; returns latencies (ms),
    makespans, server-side total_ms and the wall seconds."""
    local = threading.local()
    clients: list[httpx.Client] = []
    lock = threading.Lock()
    endpoint = url.rstrip("/") + "/allocate"

    def client() -> httpx.Client:
        if not hasattr(local, "client"):  # one keep-alive connection per worker thread
            local.client = httpx.Client(timeout=timeout_s)
            with lock:
                clients.append(local.client)
        return local.client

    def one(problem: Problem):
        body = request_body(problem, time_limit_ms)
        start = time.perf_counter()
        response = client().post(endpoint, json=body)
        latency = (time.perf_counter() - start) * 1e3
        makespan = check_response(problem, response)
        server = response.json().get("computing_times", {}).get("total_ms")
        if on_done:
            on_done()
        return latency, makespan, server

    start = time.perf_counter()
    try:
        with ThreadPoolExecutor(max_workers=concurrency) as pool:
            results = list(pool.map(one, problems))
    finally:
        for c in clients:
            c.close()
    wall = time.perf_counter() - start
    latencies = [r[0] for r in results]
    servers = [float(r[2]) for r in results if r[2] is not None]
    return latencies, [r[1] for r in results], servers, wall


def http_benchmark(
    url: str,
    *,
    sizes=DEFAULT_SIZES,
    requests: int = 100,
    large_requests: int = 20,
    refine_requests: int = 20,
    refine_ms: int = DEFAULT_REFINE_MS,
    concurrencies=DEFAULT_CONCURRENCIES,
    warmup: int = 3,
    timeout_s: float = 120.0,
    progress: bool = True,
) -> list[LoadResult]:
    """Fast path and refine, every size, every concurrency: the service's latency table."""
    modes = [("fast path", 0, None)] + (
        [("refine", refine_ms, refine_requests)] if refine_ms > 0 else []
    )
    plan = []
    for mode, limit, mode_requests in modes:
        for n, m in sizes:
            count = mode_requests or (requests if n < 500 else large_requests)
            for concurrency in concurrencies:
                plan.append((mode, limit, n, m, max(count, concurrency), concurrency))
    results = []
    with tqdm(
        total=sum(p[4] for p in plan),
        unit="req",
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
        mininterval=1.0,
    ) as bar:
        for mode, limit, n, m, count, concurrency in plan:
            bar.set_description(f"{mode} n={n} m={m} c={concurrency}")
            problems = instance_set(n, m, count, _SEED_FAMILY * 1_000_000 + 100 * n + m)
            drive(url, problems[:warmup], limit, 1, timeout_s)  # connections, caches, lazy init
            latencies, makespans, servers, wall = drive(
                url, problems, limit, concurrency, timeout_s, on_done=lambda: bar.update(1)
            )
            results.append(
                LoadResult(
                    mode=mode,
                    num_tasks=n,
                    num_robots=m,
                    concurrency=concurrency,
                    requests=len(latencies),
                    p50_ms=float(np.percentile(latencies, 50)),
                    p99_ms=float(np.percentile(latencies, 99)),
                    mean_ms=float(np.mean(latencies)),
                    requests_per_second=len(latencies) / wall,
                    mean_makespan=float(np.mean(makespans)),
                    server_total_ms_p50=float(np.median(servers)) if servers else None,
                )
            )
    return results


def policy_forward_times(
    model_path: Path | None, sizes=DEFAULT_SIZES, repeats: int = 20, torch_threads: int | None = 1
) -> tuple[list[dict], str | None]:
    """The policy's greedy ``propose`` (normalization, forward, argmax) alone, per size, in
    this process; ``(rows, None)`` or ``([], why it was skipped)``."""
    from .methods import _load_policy

    policy, reason = _load_policy(model_path, torch_threads)
    if policy is None:
        return [], reason
    rows = []
    for n, m in sizes:
        problems = instance_set(n, m, repeats + 1, _SEED_FAMILY * 1_000_000 + 100 * n + m)
        try:
            policy.propose(problems[0], 0, 0)  # warm-up
            times = []
            for problem in problems[1:]:
                start = time.perf_counter()
                policy.propose(problem, 0, 0)
                times.append((time.perf_counter() - start) * 1e3)
        except GnpnError as exc:
            return rows, f"the policy failed at n={n}, m={m}: {exc}"
        rows.append(
            {
                "n": n,
                "m": m,
                "repeats": repeats,
                "p50_ms": float(np.percentile(times, 50)),
                "p99_ms": float(np.percentile(times, 99)),
            }
        )
    return rows, None


def http_markdown(
    url: str,
    machine: dict,
    results: list[LoadResult],
    forward: list[dict],
    forward_skipped: str | None,
    refine_ms: int,
    command: str,
) -> str:
    lines = [
        "# gnPN service speed",
        "",
        f"`{command}`",
        "",
        f"Service at {url}; client and service measured {machine['date_utc']} on "
        f"{machine['cpu_model']} ({machine['cpu_cores']} cores, load average "
        f"{machine['load_average_1_5_15'][0]} at the start, "
        f"{machine['load_average_end_1_5_15'][0]} at the end), commit "
        f"{(machine['git_commit'] or 'unknown')[:12]}. Latency is end to end as the client sees "
        "it (request built, sent, answered, parsed); every answer was validated.",
        "",
        "## Fast path targets (concurrency 1, p50)",
        "",
        "| n, m | target | measured p50 | verdict |",
        "|---|---|---|---|",
    ]
    by_key = {(r.mode, r.num_tasks, r.num_robots, r.concurrency): r for r in results}
    for (n, m), target in FAST_PATH_TARGETS_MS.items():
        r = by_key.get(("fast path", n, m, 1))
        if r is None:
            lines.append(f"| {n}, {m} | ≤ {target:g} ms | not measured | — |")
        else:
            verdict = "met" if r.p50_ms <= target else "missed"
            lines.append(f"| {n}, {m} | ≤ {target:g} ms | {r.p50_ms:.1f} ms | {verdict} |")
    lines += [
        "",
        f"## Latency and throughput (refine: time_limit_ms = {refine_ms})",
        "",
        "| mode | n, m | concurrency | requests | p50 | p99 | mean | requests/s | "
        "server total_ms p50 | mean max tour |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        server = "—" if r.server_total_ms_p50 is None else f"{r.server_total_ms_p50:.1f} ms"
        lines.append(
            f"| {r.mode} | {r.num_tasks}, {r.num_robots} | {r.concurrency} | {r.requests} | "
            f"{r.p50_ms:.1f} ms | {r.p99_ms:.1f} ms | {r.mean_ms:.1f} ms | "
            f"{r.requests_per_second:.1f} | {server} | {r.mean_makespan:.3f} |"
        )
    lines += [
        "",
        "## Policy forward alone (greedy propose: normalize + forward + argmax, "
        "in the benchmark's process)",
        "",
    ]
    if forward:
        lines += ["| n, m | repeats | p50 | p99 | target (p50) |", "|---|---|---|---|---|"]
        for f in forward:
            target = FORWARD_TARGETS_MS.get((f["n"], f["m"]))
            verdict = (
                ""
                if target is None
                else (f"≤ {target:g} ms: {'met' if f['p50_ms'] <= target else 'missed'}")
            )
            lines.append(
                f"| {f['n']}, {f['m']} | {f['repeats']} | {f['p50_ms']:.2f} ms | "
                f"{f['p99_ms']:.2f} ms | {verdict} |"
            )
    if forward_skipped:
        lines.append(f"Not measured: {forward_skipped}.")
    return "\n".join(lines) + "\n"


def run_http(
    url: str,
    *,
    out_dir: Path,
    model_path: Path | None,
    command: str,
    progress: bool = True,
    torch_threads: int | None = 1,
    **options,
) -> dict:
    machine = machine_info()
    results = http_benchmark(url, progress=progress, **options)
    sizes = options.get("sizes", DEFAULT_SIZES)
    forward, forward_skipped = policy_forward_times(model_path, sizes, torch_threads=torch_threads)
    finish_machine_info(machine)
    refine_ms = options.get("refine_ms", DEFAULT_REFINE_MS)
    markdown = http_markdown(url, machine, results, forward, forward_skipped, refine_ms, command)
    data = {
        "command": command,
        "url": url,
        "machine": machine,
        "options": {k: (list(v) if isinstance(v, tuple) else v) for k, v in options.items()},
        "targets_ms": [{"n": n, "m": m, "p50_ms": t} for (n, m), t in FAST_PATH_TARGETS_MS.items()],
        "load": [r.__dict__ for r in results],
        "policy_forward": forward,
        "policy_forward_skipped": forward_skipped,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "http.md").write_text(markdown)
    write_json(out_dir / "http.json", data)
    print(markdown)
    print(f"gnpn bench: wrote {out_dir / 'http.md'}, {out_dir / 'http.json'}", file=sys.stderr)
    return data
