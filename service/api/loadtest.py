"""A bounded load test: N requests (or a duration) at concurrency C against a running service.

    python -m service.api.loadtest --url http://127.0.0.1:8000 --requests 500 --concurrency 8
    python -m service.api.loadtest --duration 120 --concurrency 8 --pid "$(pgrep -f 'gnpn serve')"

It always stops by itself: after ``--requests`` requests or ``--duration`` seconds, whichever
comes first. It reports latency percentiles, throughput and errors (any non-200, timeouts and
connection failures), and with ``--pid`` the server's resident memory before and after (its
child processes, e.g. the isolated LKH solver, included). A few warm-up requests run before
the "before" measurement, so lazily allocated buffers do not read as growth.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

import httpx
import numpy as np

from ..core.generators import Fleet, random_problem


def request_bodies(
    count: int, num_tasks: int, num_robots: int, seed: int, time_limit_ms: int
) -> list[bytes]:
    """``count`` different seeded problems (mixed fleets), serialized once up front."""
    bodies = []
    for index, child in enumerate(np.random.SeedSequence(seed).spawn(count)):
        fleet = (Fleet.SINGLE, Fleet.MULTI, Fleet.MIXED)[index % 3]
        problem = random_problem(np.random.default_rng(child), num_tasks, num_robots, fleet)
        body = {
            "robots": [{"id": f"r{j}", "depot": p.tolist()} for j, p in enumerate(problem.depots)],
            "tasks": [{"id": f"t{i}", "location": p.tolist()} for i, p in enumerate(problem.tasks)],
            "options": {"time_limit_ms": time_limit_ms, "seed": index},
        }
        bodies.append(json.dumps(body).encode())
    return bodies


def _rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def _descendants(pid: int) -> list[int]:
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            children = (task / "children").read_text().split()
        except OSError:
            continue
        for child in map(int, children):
            found += [child, *_descendants(child)]
    return found


def rss_kib(pid: int) -> dict[str, int]:
    """Resident memory of ``pid`` alone and together with all its descendants, in KiB."""
    own = _rss_kib(pid)
    total = own
    for child in _descendants(pid):
        try:
            total += _rss_kib(child)
        except OSError:  # exited meanwhile
            pass
    return {"process_kib": own, "with_children_kib": total}


@dataclass
class LoadReport:
    url: str
    concurrency: int
    requests: int
    ok: int
    errors: int
    errors_by_kind: dict[str, int]
    duration_s: float
    throughput_rps: float
    latency_ms: dict[str, float]
    rss_before: dict[str, int] | None = None
    rss_after: dict[str, int] | None = None
    rss_peak: dict[str, int] | None = None
    notes: list[str] = field(default_factory=list)


def _percentiles(latencies_ms: list[float]) -> dict[str, float]:
    if not latencies_ms:
        return {}
    values = np.asarray(latencies_ms)
    return {
        "p50": float(np.percentile(values, 50)),
        "p90": float(np.percentile(values, 90)),
        "p99": float(np.percentile(values, 99)),
        "max": float(values.max()),
        "mean": float(values.mean()),
    }


async def run_load(
    url: str,
    bodies: list[bytes],
    *,
    requests: int,
    concurrency: int,
    duration_s: float | None = None,
    warmup: int = 0,
    timeout_s: float = 60.0,
    api_key: str | None = None,
    pid: int | None = None,
) -> LoadReport:
    endpoint = url.rstrip("/") + "/allocate"
    headers = {"content-type": "application/json"}
    if api_key:
        headers["authorization"] = f"Bearer {api_key}"
    latencies: list[float] = []
    errors: Counter[str] = Counter()
    limits = httpx.Limits(max_connections=concurrency, max_keepalive_connections=concurrency)
    async with httpx.AsyncClient(timeout=timeout_s, limits=limits) as client:
        for index in range(warmup):
            await client.post(endpoint, content=bodies[index % len(bodies)], headers=headers)
        rss_before = rss_kib(pid) if pid else None
        peak = dict(rss_before) if rss_before else None
        issued = 0
        started = time.perf_counter()
        deadline = started + duration_s if duration_s else float("inf")

        async def worker() -> None:
            nonlocal issued, peak
            while issued < requests and time.perf_counter() < deadline:
                body = bodies[issued % len(bodies)]
                issued += 1  # one event loop: no lock needed
                sent = time.perf_counter()
                try:
                    response = await client.post(endpoint, content=body, headers=headers)
                except httpx.HTTPError as exc:
                    errors[type(exc).__name__] += 1
                    continue
                if response.status_code == 200:
                    latencies.append((time.perf_counter() - sent) * 1e3)
                else:
                    errors[f"http_{response.status_code}"] += 1
                if pid and issued % 50 == 0:
                    now = rss_kib(pid)
                    peak = {k: max(v, now[k]) for k, v in peak.items()} if peak else now

        await asyncio.gather(*(worker() for _ in range(concurrency)))
        elapsed = time.perf_counter() - started
    rss_after = rss_kib(pid) if pid else None
    if peak and rss_after:
        peak = {k: max(v, rss_after[k]) for k, v in peak.items()}
    total = len(latencies) + sum(errors.values())
    return LoadReport(
        url=url,
        concurrency=concurrency,
        requests=total,
        ok=len(latencies),
        errors=sum(errors.values()),
        errors_by_kind=dict(errors),
        duration_s=elapsed,
        throughput_rps=total / elapsed if elapsed > 0 else 0.0,
        latency_ms=_percentiles(latencies),
        rss_before=rss_before,
        rss_after=rss_after,
        rss_peak=peak,
    )


def _format(report: LoadReport) -> str:
    lines = [
        f"{report.requests} requests at concurrency {report.concurrency} in "
        f"{report.duration_s:.1f} s: {report.throughput_rps:.1f} req/s, "
        f"{report.ok} ok, {report.errors} errors {report.errors_by_kind or ''}".rstrip(),
    ]
    if report.latency_ms:
        lat = report.latency_ms
        lines.append(
            f"latency ms: p50 {lat['p50']:.1f}  p90 {lat['p90']:.1f}  p99 {lat['p99']:.1f}  "
            f"max {lat['max']:.1f}  mean {lat['mean']:.1f}"
        )
    if report.rss_before and report.rss_after:
        b, a, p = report.rss_before, report.rss_after, report.rss_peak or report.rss_after
        lines.append(
            f"server RSS MiB: before {b['process_kib'] / 1024:.1f}, after "
            f"{a['process_kib'] / 1024:.1f}, peak {p['process_kib'] / 1024:.1f} "
            f"(with children: {b['with_children_kib'] / 1024:.1f} -> "
            f"{a['with_children_kib'] / 1024:.1f})"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m service.api.loadtest", description=__doc__)
    parser.add_argument("--url", default="http://127.0.0.1:8000")
    parser.add_argument("--requests", type=int, default=1_000_000, help="stop after this many")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many s")
    parser.add_argument("--concurrency", type=int, default=8)
    parser.add_argument("--tasks", type=int, default=100, help="tasks per request")
    parser.add_argument("--robots", type=int, default=5, help="robots per request")
    parser.add_argument("--time-limit-ms", type=int, default=0, help="0: the fast path")
    parser.add_argument("--problems", type=int, default=16, help="distinct problems to cycle")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--warmup", type=int, default=10)
    parser.add_argument("--timeout", type=float, default=60.0, help="per request, seconds")
    parser.add_argument("--api-key", default=None)
    parser.add_argument("--pid", type=int, default=None, help="server pid, for RSS")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    args = parser.parse_args(argv)
    if args.duration is None and args.requests >= 1_000_000:
        parser.error("give --requests or --duration: the load test must stop by itself")
    if args.concurrency < 1 or args.requests < 1:
        parser.error("--concurrency and --requests must be positive")
    bodies = request_bodies(args.problems, args.tasks, args.robots, args.seed, args.time_limit_ms)
    report = asyncio.run(
        run_load(
            args.url,
            bodies,
            requests=args.requests,
            concurrency=args.concurrency,
            duration_s=args.duration,
            warmup=args.warmup,
            timeout_s=args.timeout,
            api_key=args.api_key,
            pid=args.pid,
        )
    )
    print(json.dumps(asdict(report), indent=2) if args.json else _format(report))
    return 0 if report.errors == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
