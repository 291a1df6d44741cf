"""``gnpn bench``: the quality benchmark, or with ``--http URL`` the service speed benchmark
(``--load``: a bounded load test of the service instead)."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any

from .instances import GROUPS, catalogue
from .methods import DEFAULT_METHODS, DEFAULT_ORTOOLS_INSTANCES, DEFAULT_TORCH_THREADS

_METHODS_HELP = (
    "comma-separated method rows (default: {}). Keys: gnpn | untrained | sweep | nearest-depot "
    "| baseline, optionally with -bestK (best of greedy + K samples) and -refine[MS] (search "
    "within MS ms, or the set's budget T without MS); ortools (T), ortools-10x (10 T), "
    "ortoolsMS; -mds after the allocator (gnpn-mds, gnpn-mds-refine) solves the matrix-only "
    "version of each problem (MDS coordinates). Methods that need the checkpoint or the "
    "search package are skipped with a message when those are missing.".format(
        ",".join(DEFAULT_METHODS)
    )
)


def _int_list(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected integers like 0,100, got {text!r}") from exc


def _sizes(text: str) -> tuple[tuple[int, int], ...]:
    sizes = []
    for pair in text.split(","):
        try:
            n, m = (int(v) for v in pair.split("x"))
        except ValueError as exc:
            raise argparse.ArgumentTypeError(
                f"expected sizes like 50x5,100x10, got {text!r}"
            ) from exc
        sizes.append((n, m))
    return tuple(sizes)


def register(subparsers: Any) -> None:
    """Add ``bench`` to ``gnpn``'s subparsers (argparse's ``_SubParsersAction``)."""
    parser = subparsers.add_parser(
        "bench",
        help="benchmark quality and speed (tables, JSON, plots)",
        description=__doc__,
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="a small subset (5 instances of 50x5 and 100x10, eil51, 100 ms "
        "budgets) that runs in well under two minutes",
    )
    parser.add_argument(
        "--sets",
        default=None,
        help=f"comma-separated set or group names ({', '.join(GROUPS)}; sets: "
        f"{', '.join(catalogue())}); default: all",
    )
    parser.add_argument("--methods", default=None, help=_METHODS_HELP)
    parser.add_argument(
        "--instances",
        type=int,
        default=None,
        help="instances per random set (default: 200 up to n = 200, 50 for "
        "n = 500, 20 for n = 1000)",
    )
    parser.add_argument(
        "--ortools-instances",
        type=int,
        default=None,
        help=f"OR-Tools runs on the first N instances of each set "
        f"(default {DEFAULT_ORTOOLS_INSTANCES}; 0 = all)",
    )
    parser.add_argument(
        "--ortools-solution-limit",
        type=int,
        default=None,
        help="OR-Tools rows stop after N solutions instead of at their time limit: the same "
        "answers on any machine, however loaded (tests, reproducible tables); the "
        "quality-versus-time curve still runs OR-Tools by time (default: by time)",
    )
    parser.add_argument(
        "--refine-instances",
        type=int,
        default=None,
        help="refine rows (-refine) run on the first N instances of each set (default: all)",
    )
    parser.add_argument(
        "--time-limit-ms",
        type=int,
        default=None,
        help="override the refine budget T of every set (default: 1 s up to "
        "n = 200, 5 s n = 500, 10 s n = 1000, 2 s mTSPLib)",
    )
    parser.add_argument(
        "--search-workers",
        type=int,
        default=0,
        help="helper search processes a refine row may run on idle cores (the service's "
        "default is cores - 1; 0 keeps every solve on one core, for two streams side by side)",
    )
    parser.add_argument(
        "--model", type=Path, default=None, help="checkpoint directory (default: model_store/gnpn)"
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=DEFAULT_TORCH_THREADS,
        help="torch threads of the policy (0: torch's default)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default benchmarks/results, or benchmarks/results/quick with --quick)",
    )
    parser.add_argument(
        "--curve-set",
        default=None,
        help="set of the quality-versus-time curve (default uniform-100x10)",
    )
    parser.add_argument(
        "--curve-instances", type=int, default=None, help="instances of the curve (default 20)"
    )
    parser.add_argument(
        "--curve-budgets",
        type=_int_list,
        default=None,
        help="curve budgets in ms (default 0,100,300,1000,3000)",
    )
    parser.add_argument("--no-curve", action="store_true", help="skip the quality-time curve")
    parser.add_argument("--no-plots", action="store_true", help="write no figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument(
        "--no-bounds",
        action="store_true",
        help="compute no certified lower bounds (and no gaps to them)",
    )
    parser.add_argument(
        "--bounds-cache",
        type=Path,
        default=None,
        help="JSON file the lower bounds are cached in between runs (default: bounds.json in "
        "the output folder)",
    )
    http = parser.add_argument_group("service speed (--http)")
    http.add_argument(
        "--http",
        metavar="URL",
        default=None,
        help="drive the service at URL instead of running the quality benchmark",
    )
    http.add_argument(
        "--http-sizes",
        type=_sizes,
        default=None,
        help="sizes as NxM (default 50x5,100x10,200x10,500x10,1000x10)",
    )
    http.add_argument(
        "--http-requests",
        type=int,
        default=100,
        help="fast-path requests per size and concurrency for n < 500",
    )
    http.add_argument(
        "--http-large-requests",
        type=int,
        default=20,
        help="fast-path requests per size and concurrency for n >= 500",
    )
    http.add_argument(
        "--http-refine-requests",
        type=int,
        default=20,
        help="refine requests per size and concurrency",
    )
    http.add_argument(
        "--http-refine-ms",
        type=int,
        default=1000,
        help="time_limit_ms of the refine requests (0: fast path only)",
    )
    http.add_argument(
        "--http-concurrency", type=_int_list, default=(1, 8), help="concurrency levels"
    )
    http.add_argument(
        "--api-key", default=None, help="sent as a Bearer token (a service with GNPN_API_KEY)"
    )
    http.add_argument(
        "--timeout",
        type=float,
        default=None,
        help="per request, seconds (default 120, with --load 60)",
    )
    load = parser.add_argument_group(
        "service load (--http URL --load): stops after --requests or --duration, "
        "whichever comes first"
    )
    load.add_argument(
        "--load",
        action="store_true",
        help="a bounded load test at one concurrency instead of the latency table",
    )
    load.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    load.add_argument("--requests", type=int, default=None, help="stop after N requests")
    load.add_argument("--concurrency", type=int, default=8, help="requests in flight")
    load.add_argument("--load-tasks", type=int, default=100, help="tasks per request")
    load.add_argument("--load-robots", type=int, default=5, help="robots per request")
    load.add_argument(
        "--load-time-limit-ms", type=int, default=0, help="time_limit_ms (0: the fast path)"
    )
    load.add_argument(
        "--load-problems", type=int, default=16, help="distinct seeded problems, cycled"
    )
    load.add_argument("--load-seed", type=int, default=0, help="seed of the problem pool")
    load.add_argument(
        "--warmup", type=int, default=10, help="requests before measuring (not counted)"
    )
    load.add_argument(
        "--server-pid",
        type=int,
        default=None,
        help="the server's pid: report its resident memory (child processes included) "
        "before, after and at the peak",
    )
    load.add_argument("--json", action="store_true", help="print the load report as JSON")
    parser.set_defaults(func=main, bench_parser=parser)


def main(args: argparse.Namespace) -> int:
    from .runner import BenchmarkFailure

    command = "gnpn " + shlex.join(sys.argv[1:]) if sys.argv[1:2] == ["bench"] else "gnpn bench"
    try:
        if args.load:
            return _main_load(args, command)
        if args.http:
            return _main_http(args, command)
        return _main_suite(args, command)
    except BenchmarkFailure as exc:
        print(f"gnpn bench: FAILED: {exc}", file=sys.stderr)
        return 1
    except ValueError as exc:  # bad --sets / --methods
        print(f"gnpn bench: {exc}", file=sys.stderr)
        return 2


def _main_suite(args: argparse.Namespace, command: str) -> int:
    from .suite import SuiteConfig, quick_config, run_suite

    if args.ortools_solution_limit is not None and args.ortools_solution_limit < 1:
        raise ValueError("--ortools-solution-limit must be >= 1")

    ortools = args.ortools_instances
    overrides = {
        "sets": args.sets,
        "methods": args.methods,
        "instances": args.instances,
        "ortools_instances": None if ortools is None else (ortools or None),
        "refine_instances": args.refine_instances or None,
        "time_limit_ms": args.time_limit_ms,
        "search_workers": args.search_workers,
        "ortools_solution_limit": args.ortools_solution_limit,
        "model_path": args.model,
        "torch_threads": args.threads or None,
        "out_dir": args.out,
        "curve_set": args.curve_set,
        "curve_instances": args.curve_instances,
        "curve_budgets_ms": args.curve_budgets,
    }
    if args.quick:
        config = quick_config(**overrides)
    else:
        config = SuiteConfig()
        for key, value in overrides.items():
            if value is not None:
                setattr(config, key, value)
        if ortools == 0:
            config.ortools_instances = None  # 0 means every instance
    config.curve = not args.no_curve
    config.plots = not args.no_plots
    config.progress = not args.no_progress
    config.bounds = not args.no_bounds
    config.bounds_cache = args.bounds_cache
    config.command = command
    run_suite(config)
    return 0


def _main_http(args: argparse.Namespace, command: str) -> int:
    import httpx

    from .http_driver import DEFAULT_SIZES, run_http

    try:
        run_http(
            args.http,
            out_dir=args.out or Path("benchmarks/results"),
            model_path=args.model,
            torch_threads=args.threads or None,
            command=command,
            progress=not args.no_progress,
            sizes=args.http_sizes or DEFAULT_SIZES,
            requests=args.http_requests,
            large_requests=args.http_large_requests,
            refine_requests=args.http_refine_requests,
            refine_ms=args.http_refine_ms,
            concurrencies=args.http_concurrency,
            timeout_s=120.0 if args.timeout is None else args.timeout,
            api_key=args.api_key,
        )
    except httpx.HTTPError as exc:
        print(f"gnpn bench: cannot reach the service at {args.http}: {exc}", file=sys.stderr)
        return 1
    return 0


def _main_load(args: argparse.Namespace, command: str) -> int:
    """``--http URL --load``: prints the load report; exit status 1 when any request failed."""
    import json
    from dataclasses import asdict

    from .http_driver import format_load, load_calls, run_load

    parser: argparse.ArgumentParser = args.bench_parser
    if not args.http:
        parser.error("--load needs --http URL")
    if args.duration is None and args.requests is None:
        parser.error("--load needs --requests or --duration: the load test must stop by itself")
    if args.concurrency < 1 or (args.requests is not None and args.requests < 1):
        parser.error("--concurrency and --requests must be positive")
    if args.duration is not None and args.duration <= 0:
        parser.error("--duration must be positive")
    if args.load_problems < 1 or args.load_robots < 1 or args.load_tasks < 0:
        parser.error("--load-problems and --load-robots must be positive")
    calls = load_calls(
        args.load_problems,
        args.load_tasks,
        args.load_robots,
        args.load_seed,
        args.load_time_limit_ms,
    )
    report = run_load(
        args.http,
        calls,
        concurrency=args.concurrency,
        requests=args.requests,
        duration_s=args.duration,
        warmup=args.warmup,
        timeout_s=60.0 if args.timeout is None else args.timeout,
        api_key=args.api_key,
        pid=args.server_pid,
    )
    if args.json:
        print(json.dumps({"command": command, **asdict(report)}, indent=2))
    else:
        print(f"`{command}`")
        print(format_load(report))
    return 0 if report.errors == 0 else 1
