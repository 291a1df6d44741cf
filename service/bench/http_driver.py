"""``gnpn bench --http URL``: the one HTTP driver, measuring a running service as a client sees it.

Two modes share one engine (``drive``: worker threads, one keep-alive connection each, bodies
serialized before the clock starts, every answer checked after it stops):

- **latency table** (the default): for each problem size and each concurrency (1 and 8 by
  default), fast path (``time_limit_ms = 0``) and refine, it sends seeded requests and reports
  p50 / p99 latency and requests per second; any error or invalid answer fails the run. It also
  times the policy's greedy ``propose`` alone in this process, per size, when a checkpoint is
  there. Writes ``http.md`` and ``http.json``.
- **load** (``--load``): a bounded load test, N requests or a duration at concurrency C, cycling
  a pool of seeded problems (single depot, one depot per robot and mixed fleets). It counts
  errors by kind (any non-200, timeouts, connection failures, invalid answers) instead of
  stopping, and with ``--server-pid`` reports the server's resident memory before, after and at
  its peak, its child processes (the isolated LKH workers) included. Prints a short report (or
  JSON); the exit status is 1 when any request failed.

Request bodies are built with the API's own request model (``service.api.schemas``), so the
driver cannot send what the contract does not allow. Latency runs from sending a body to having
the whole answer; percentiles come from ``percentiles`` (numpy's linear interpolation) in
every mode and table. The contract and the targets are in docs/architecture.md and
docs/benchmarks.md.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from ..api.schemas import AllocateOptions, AllocateRequest, ObjectiveSpec, Robot, Task
from ..core import Fleet, GnpnError, InvalidSolutionError, Problem, Solution, instance_set
from ..core.generators import random_problem
from .machine import finish_machine_info, machine_info
from .progress import progress_bar
from .report import write_json
from .runner import BenchmarkFailure

Size = tuple[int, int]

#: (n, m) -> fast-path p50 target in ms, one request at a time, end to end (docs/benchmarks.md).
FAST_PATH_TARGETS_MS: dict[Size, float] = {(50, 5): 10.0, (100, 10): 15.0, (1000, 10): 250.0}

DEFAULT_SIZES: tuple[Size, ...] = ((50, 5), (100, 10), (200, 10), (500, 10), (1000, 10))
DEFAULT_CONCURRENCIES: tuple[int, ...] = (1, 8)
DEFAULT_REFINE_MS = 1000
#: (n, m) -> target for the policy's forward pass alone, on one core (docs/benchmarks.md).
FORWARD_TARGETS_MS: dict[Size, float] = {(1000, 10): 20.0}
#: Requests are drawn from their own seed family (45), apart from the quality sets.
_SEED_FAMILY = 45
#: How often the load mode samples the server's memory for its peak.
_RSS_INTERVAL_S = 0.5


# ---------------------------------------------------------------------------------------------
# Requests, answers, percentiles


def allocate_request(problem: Problem, time_limit_ms: int, seed: int = 0) -> AllocateRequest:
    """The request for ``problem`` (robots ``r0..``, tasks ``t0..``), validated by the API model."""
    return AllocateRequest(
        robots=[Robot(id=f"r{j}", depot=p.tolist()) for j, p in enumerate(problem.depots)],
        tasks=[Task(id=f"t{i}", location=p.tolist()) for i, p in enumerate(problem.tasks)],
        objective=ObjectiveSpec(makespan_weight=0.9),
        # validated from a mapping so that only these two options count as set (exclude_unset)
        options=AllocateOptions.model_validate({"time_limit_ms": time_limit_ms, "seed": seed}),
    )


@dataclass(frozen=True)
class Call:
    """One prepared request: the problem it encodes (to check the answer), the request model
    and its serialized body."""

    problem: Problem
    request: AllocateRequest
    body: bytes


def make_call(problem: Problem, time_limit_ms: int, seed: int = 0) -> Call:
    request = allocate_request(problem, time_limit_ms, seed)
    return Call(problem, request, request.model_dump_json(exclude_unset=True).encode())


def request_body(problem: Problem, time_limit_ms: int, seed: int = 0) -> bytes:
    """The JSON body for ``problem``: the fields ``allocate_request`` sets (defaults implicit)."""
    return make_call(problem, time_limit_ms, seed).body


def latency_calls(problems: Sequence[Problem], time_limit_ms: int) -> list[Call]:
    """The latency table's requests: one per problem, ``seed = 0``."""
    return [make_call(p, time_limit_ms) for p in problems]


def load_calls(
    count: int, num_tasks: int, num_robots: int, seed: int, time_limit_ms: int
) -> list[Call]:
    """The load mode's pool: ``count`` seeded problems cycling single depot, one depot per
    robot and mixed fleets; request ``k`` carries ``seed = k``."""
    calls = []
    for index, child in enumerate(np.random.SeedSequence(seed).spawn(count)):
        fleet = (Fleet.SINGLE, Fleet.MULTI, Fleet.MIXED)[index % 3]
        problem = random_problem(np.random.default_rng(child), num_tasks, num_robots, fleet)
        calls.append(make_call(problem, time_limit_ms, seed=index))
    return calls


def percentiles(values: Sequence[float]) -> dict[str, float]:
    """p50, p90, p99 (numpy's linear interpolation), max and mean; ``{}`` for no values."""
    if not len(values):
        return {}
    array = np.asarray(values, dtype=float)
    p50, p90, p99 = np.percentile(array, [50, 90, 99])
    return {
        "p50": float(p50),
        "p90": float(p90),
        "p99": float(p99),
        "max": float(array.max()),
        "mean": float(array.mean()),
    }


def check_response(problem: Problem, response: httpx.Response) -> float:
    """Validate one answer against its problem; returns its makespan. Raises BenchmarkFailure."""
    return _check(problem, response)[0]


def _check(problem: Problem, response: httpx.Response) -> tuple[float, float | None]:
    """``check_response``, also returning the server's ``computing_times.total_ms``."""
    if response.status_code != 200:
        raise BenchmarkFailure(f"HTTP {response.status_code}: {response.text[:300]}")
    try:
        body = response.json()
        routes = body["routes"]
        robot_ids = [f"r{j}" for j in range(problem.num_robots)]
        if not isinstance(routes, list) or [r.get("robot_id") for r in routes] != robot_ids:
            raise BenchmarkFailure("routes must list every robot once, in request order")
        solution = Solution.from_lists(
            [[int(str(t).removeprefix("t")) for t in r["task_ids"]] for r in routes]
        )
        solution.validate(problem)
        reported = float(body.get("summary", {}).get("makespan", np.nan))
        server = body.get("computing_times", {}).get("total_ms")
        server_ms = None if server is None else float(server)
    except (InvalidSolutionError, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise BenchmarkFailure(f"invalid solution from the service: {exc}") from exc
    lengths = solution.lengths(problem)
    makespan = float(lengths.max()) if len(lengths) else 0.0
    if not abs(reported - makespan) <= 1e-6 * max(1.0, makespan):
        raise BenchmarkFailure(f"service reports makespan {reported}, routes measure {makespan}")
    return makespan, server_ms


# ---------------------------------------------------------------------------------------------
# The engine


@dataclass(frozen=True)
class Outcome:
    """One answered and valid request."""

    latency_ms: float
    makespan: float
    server_total_ms: float | None


@dataclass
class DriveResult:
    outcomes: list[Outcome]
    errors: Counter[str]  # kind -> count: http_<status>, invalid_answer, httpx exception name
    first_failure: Exception | None  # BenchmarkFailure or the httpx error, for fail-fast modes
    wall_s: float

    @property
    def latencies_ms(self) -> list[float]:
        return [o.latency_ms for o in self.outcomes]

    @property
    def finished(self) -> int:
        return len(self.outcomes) + sum(self.errors.values())


def drive(
    url: str,
    calls: Sequence[Call],
    *,
    concurrency: int,
    requests: int | None = None,
    duration_s: float | None = None,
    timeout_s: float = 60.0,
    api_key: str | None = None,
    stop_on_error: bool = False,
    on_done: Callable[[], object] | None = None,
) -> DriveResult:
    """POST ``calls`` (cycled) to ``url``/allocate with ``concurrency`` requests in flight.

    Stops after ``requests`` requests (default: each call once), after ``duration_s`` seconds
    (requests in flight then still finish), or, with ``stop_on_error``, at the first failure.
    """
    total = len(calls) if requests is None else requests
    if not calls:
        total = 0
    endpoint = url.rstrip("/") + "/allocate"
    headers = {"content-type": "application/json"}
    if api_key:
        headers["authorization"] = f"Bearer {api_key}"
    lock = threading.Lock()
    outcomes: list[Outcome] = []
    errors: Counter[str] = Counter()
    failures: list[Exception] = []
    issued = 0
    stop = threading.Event()
    started = time.perf_counter()
    deadline = started + duration_s if duration_s is not None else float("inf")

    def next_call() -> Call | None:
        nonlocal issued
        with lock:
            if stop.is_set() or issued >= total or time.perf_counter() >= deadline:
                return None
            call = calls[issued % len(calls)]
            issued += 1
            return call

    def failed(kind: str, exc: Exception) -> None:
        with lock:
            errors[kind] += 1
            failures.append(exc)
        if stop_on_error:
            stop.set()

    def worker() -> None:
        with httpx.Client(timeout=timeout_s) as client:
            while (call := next_call()) is not None:
                sent = time.perf_counter()
                try:
                    response = client.post(endpoint, content=call.body, headers=headers)
                except httpx.HTTPError as exc:
                    failed(type(exc).__name__, exc)
                    continue
                latency_ms = (time.perf_counter() - sent) * 1e3
                try:
                    makespan, server_ms = _check(call.problem, response)
                except BenchmarkFailure as exc:
                    status = response.status_code
                    failed("invalid_answer" if status == 200 else f"http_{status}", exc)
                    continue
                outcome = Outcome(latency_ms, makespan, server_ms)
                with lock:
                    outcomes.append(outcome)
                if on_done is not None:
                    on_done()

    threads = [threading.Thread(target=worker, daemon=True) for _ in range(max(1, concurrency))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    wall = time.perf_counter() - started
    return DriveResult(outcomes, errors, failures[0] if failures else None, wall)


def _raise_first_failure(result: DriveResult) -> None:
    if result.first_failure is not None:
        raise result.first_failure


# ---------------------------------------------------------------------------------------------
# Latency table (gnpn bench --http URL)


@dataclass
class LatencyRow:
    """One row of http.md / one record of http.json's ``load`` list."""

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


def http_benchmark(
    url: str,
    *,
    sizes: Sequence[Size] = DEFAULT_SIZES,
    requests: int = 100,
    large_requests: int = 20,
    refine_requests: int = 20,
    refine_ms: int = DEFAULT_REFINE_MS,
    concurrencies: Sequence[int] = DEFAULT_CONCURRENCIES,
    warmup: int = 3,
    timeout_s: float = 120.0,
    api_key: str | None = None,
    progress: bool = True,
) -> list[LatencyRow]:
    """Fast path and refine, every size, every concurrency: the service's latency table.
    Raises BenchmarkFailure (or the httpx error) at the first failed or invalid answer."""
    modes: list[tuple[str, int, int | None]] = [("fast path", 0, None)]
    if refine_ms > 0:
        modes.append(("refine", refine_ms, refine_requests))
    plan = []
    for mode, limit, mode_requests in modes:
        for n, m in sizes:
            count = mode_requests or (requests if n < 500 else large_requests)
            for concurrency in concurrencies:
                plan.append((mode, limit, n, m, max(count, concurrency), concurrency))
    rows = []
    with progress_bar(sum(p[4] for p in plan), "req", enabled=progress) as bar:
        for mode, limit, n, m, count, concurrency in plan:
            bar.set_description(f"{mode} n={n} m={m} c={concurrency}")
            problems = instance_set(n, m, count, _SEED_FAMILY * 1_000_000 + 100 * n + m)
            calls = latency_calls(problems, limit)
            options: dict[str, Any] = dict(timeout_s=timeout_s, api_key=api_key, stop_on_error=True)
            # connections, caches, lazy initialization
            _raise_first_failure(drive(url, calls[:warmup], concurrency=1, **options))
            result = drive(url, calls, concurrency=concurrency, on_done=bar.update, **options)
            _raise_first_failure(result)
            latency = percentiles(result.latencies_ms)
            servers = [o.server_total_ms for o in result.outcomes if o.server_total_ms is not None]
            rows.append(
                LatencyRow(
                    mode=mode,
                    num_tasks=n,
                    num_robots=m,
                    concurrency=concurrency,
                    requests=len(result.outcomes),
                    p50_ms=latency["p50"],
                    p99_ms=latency["p99"],
                    mean_ms=latency["mean"],
                    requests_per_second=len(result.outcomes) / result.wall_s,
                    mean_makespan=float(np.mean([o.makespan for o in result.outcomes])),
                    server_total_ms_p50=percentiles(servers)["p50"] if servers else None,
                )
            )
    return rows


def policy_forward_times(
    model_path: Path | None,
    sizes: Sequence[Size] = DEFAULT_SIZES,
    repeats: int = 20,
    torch_threads: int | None = 1,
) -> tuple[list[dict[str, Any]], str | None]:
    """The policy's greedy ``propose`` (normalization, forward, argmax) alone, per size, in
    this process; ``(rows, None)`` or ``([], why it was skipped)``."""
    from .methods import _load_policy

    policy, reason = _load_policy(model_path, torch_threads)
    if policy is None:
        return [], reason
    rows: list[dict[str, Any]] = []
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
        stats = percentiles(times)
        rows.append(
            {"n": n, "m": m, "repeats": repeats, "p50_ms": stats["p50"], "p99_ms": stats["p99"]}
        )
    return rows, None


def http_markdown(
    url: str,
    machine: dict[str, Any],
    results: Sequence[LatencyRow],
    forward: Sequence[dict[str, Any]],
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
        "it, from sending the (already serialized) request to having the whole answer; every "
        "answer was then validated.",
        "",
        "## Fast path targets (concurrency 1, p50)",
        "",
        "| n, m | target | measured p50 | verdict |",
        "|---|---|---|---|",
    ]
    by_key = {(r.mode, r.num_tasks, r.num_robots, r.concurrency): r for r in results}
    for (n, m), target in FAST_PATH_TARGETS_MS.items():
        row = by_key.get(("fast path", n, m, 1))
        if row is None:
            lines.append(f"| {n}, {m} | ≤ {target:g} ms | not measured | — |")
        else:
            verdict = "met" if row.p50_ms <= target else "missed"
            lines.append(f"| {n}, {m} | ≤ {target:g} ms | {row.p50_ms:.1f} ms | {verdict} |")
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
            goal = FORWARD_TARGETS_MS.get((f["n"], f["m"]))
            verdict = (
                ""
                if goal is None
                else f"≤ {goal:g} ms: {'met' if f['p50_ms'] <= goal else 'missed'}"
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
    sizes: Sequence[Size] = DEFAULT_SIZES,
    refine_ms: int = DEFAULT_REFINE_MS,
    **options: Any,
) -> dict[str, Any]:
    """The latency table, the policy's forward times, http.md and http.json in ``out_dir``.
    ``options`` go to ``http_benchmark`` (and are recorded in http.json)."""
    machine = machine_info()
    results = http_benchmark(url, sizes=sizes, refine_ms=refine_ms, progress=progress, **options)
    forward, forward_skipped = policy_forward_times(model_path, sizes, torch_threads=torch_threads)
    finish_machine_info(machine)
    markdown = http_markdown(url, machine, results, forward, forward_skipped, refine_ms, command)
    recorded = {"sizes": [list(s) for s in sizes], "refine_ms": refine_ms, **options}
    recorded.pop("api_key", None)
    data = {
        "command": command,
        "url": url,
        "machine": machine,
        "options": {k: (list(v) if isinstance(v, tuple) else v) for k, v in recorded.items()},
        "targets_ms": [{"n": n, "m": m, "p50_ms": t} for (n, m), t in FAST_PATH_TARGETS_MS.items()],
        "load": [asdict(r) for r in results],
        "policy_forward": forward,
        "policy_forward_skipped": forward_skipped,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "http.md").write_text(markdown)
    write_json(out_dir / "http.json", data)
    print(markdown)
    print(f"gnpn bench: wrote {out_dir / 'http.md'}, {out_dir / 'http.json'}", file=sys.stderr)
    return data


# ---------------------------------------------------------------------------------------------
# Load (gnpn bench --http URL --load)


def _rss_of(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def _descendants(pid: int) -> list[int]:
    found: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            children = (task / "children").read_text().split()
        except OSError:
            continue
        for child in map(int, children):
            found += [child, *_descendants(child)]
    return found


def rss_kib(pid: int) -> dict[str, int]:
    """Resident memory of ``pid`` alone and together with all its descendants, in KiB (Linux)."""
    own = _rss_of(pid)
    total = own
    for child in _descendants(pid):
        try:
            total += _rss_of(child)
        except OSError:  # exited meanwhile
            pass
    return {"process_kib": own, "with_children_kib": total}


class _PeakMemory:
    """Samples ``rss_kib(pid)`` every ``interval_s`` in a thread while in the ``with`` block."""

    def __init__(self, pid: int, start: dict[str, int], interval_s: float = _RSS_INTERVAL_S):
        self.pid, self.interval_s, self.peak = pid, interval_s, dict(start)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def sample(self) -> None:
        try:
            now = rss_kib(self.pid)
        except OSError:  # the server went away: the requests will say so
            return
        self.peak = {k: max(v, now[k]) for k, v in self.peak.items()}

    def _run(self) -> None:
        while not self._stop.wait(self.interval_s):
            self.sample()

    def __enter__(self) -> _PeakMemory:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


@dataclass
class LoadReport:
    """What ``--load`` measures (its ``--json`` output)."""

    url: str
    concurrency: int
    requests: int  # finished: ok + errors
    ok: int
    errors: int
    errors_by_kind: dict[str, int]
    duration_s: float
    throughput_rps: float  # finished requests (errors included) per second
    latency_ms: dict[str, float]  # percentiles of the ok requests
    num_tasks: int = 0
    num_robots: int = 0
    time_limit_ms: int = 0
    distinct_problems: int = 0
    warmup: int = 0
    rss_before: dict[str, int] | None = None
    rss_after: dict[str, int] | None = None
    rss_peak: dict[str, int] | None = None
    first_error: str | None = None


def run_load(
    url: str,
    calls: Sequence[Call],
    *,
    concurrency: int,
    requests: int | None = None,
    duration_s: float | None = None,
    warmup: int = 0,
    timeout_s: float = 60.0,
    api_key: str | None = None,
    pid: int | None = None,
) -> LoadReport:
    """Warm up (``warmup`` requests, one at a time, not counted), read the server's memory,
    then drive the load until ``requests`` or ``duration_s``, whichever comes first."""
    if requests is None and duration_s is None:
        raise ValueError("a load run needs requests or duration_s: it must stop by itself")
    options: dict[str, Any] = dict(timeout_s=timeout_s, api_key=api_key)
    drive(url, calls, concurrency=1, requests=warmup, **options)
    load: dict[str, Any] = dict(
        concurrency=concurrency,
        requests=sys.maxsize if requests is None else requests,
        duration_s=duration_s,
        **options,
    )
    rss_before = rss_kib(pid) if pid else None
    rss_after: dict[str, int] | None = None
    rss_peak: dict[str, int] | None = None
    if pid and rss_before:
        with _PeakMemory(pid, rss_before) as memory:
            result = drive(url, calls, **load)
        rss_after = rss_kib(pid)
        rss_peak = {k: max(v, rss_after[k]) for k, v in memory.peak.items()}
    else:
        result = drive(url, calls, **load)
    finished = result.finished
    first = calls[0].problem if calls else None
    return LoadReport(
        url=url,
        concurrency=concurrency,
        requests=finished,
        ok=len(result.outcomes),
        errors=sum(result.errors.values()),
        errors_by_kind=dict(result.errors),
        duration_s=result.wall_s,
        throughput_rps=finished / result.wall_s if result.wall_s > 0 else 0.0,
        latency_ms=percentiles(result.latencies_ms),
        num_tasks=first.num_tasks if first else 0,
        num_robots=first.num_robots if first else 0,
        time_limit_ms=calls[0].request.options.time_limit_ms if calls else 0,
        distinct_problems=len(calls),
        warmup=warmup,
        rss_before=rss_before,
        rss_after=rss_after,
        rss_peak=rss_peak,
        first_error=None if result.first_failure is None else str(result.first_failure)[:300],
    )


def format_load(report: LoadReport) -> str:
    """The load report as text: the first three lines keep the load test's historical format."""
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
    lines.append(
        f"workload: {report.distinct_problems} distinct problems of {report.num_tasks} tasks and "
        f"{report.num_robots} robots (single depot, one depot per robot, mixed) cycled, "
        f"time_limit_ms {report.time_limit_ms}, {report.warmup} warm-up requests not counted"
    )
    if report.first_error:
        lines.append(f"first error: {report.first_error}")
    return "\n".join(lines)
