"""``gnpn solve``: solve one request offline and print the tours.

    gnpn solve examples/single_depot.json --allocator sweep
    gnpn solve --mtsplib eil51 --robots 5 --allocator sweep --json

A file holds exactly the body of ``POST /allocate`` and is read with the service's own request
schema and mapping (``service.api.schemas`` / ``service.api.mapping``), so a file that works
here works against the service and fails here the way it would fail there. ``--json`` prints
the service's response body.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import __version__

ALLOCATOR_CHOICES = ("gnpn", "sweep", "nearest-depot", "baseline")
EXIT_INVALID_INPUT = 2
EXIT_SOLVE_FAILED = 3


def _non_negative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def register(subparsers) -> None:
    from .core.tsplib import MTSPLIB_INSTANCES

    parser = subparsers.add_parser(
        "solve",
        help="solve one request (a JSON file or an mTSPLib instance) and print the tours",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "file", nargs="?", type=Path, help="request JSON (the POST /allocate body); - for stdin"
    )
    source.add_argument("--mtsplib", choices=MTSPLIB_INSTANCES, help="a bundled mTSPLib instance")
    parser.add_argument(
        "--robots", type=_positive_int, default=5, help="robots for --mtsplib (default 5)"
    )
    parser.add_argument("--allocator", choices=ALLOCATOR_CHOICES, default="gnpn")
    parser.add_argument(
        "--time-limit",
        type=_non_negative_int,
        metavar="MS",
        help="search time in ms (overrides options.time_limit_ms; 0 = allocation + LKH only)",
    )
    parser.add_argument("--seed", type=_non_negative_int, help="overrides options.seed")
    parser.add_argument("--model", type=Path, help="checkpoint directory for --allocator gnpn")
    parser.add_argument("--json", action="store_true", help="print the response JSON")
    parser.set_defaults(func=run)


def mtsplib_request(name: str, num_robots: int) -> dict:
    """An mTSPLib instance as a request body: robots robot-1.., tasks named by TSPLIB node id."""
    from .core.tsplib import load_mtsplib

    problem = load_mtsplib(name, num_robots)
    return {
        "robots": [
            {"id": f"robot-{j + 1}", "depot": depot.tolist()}
            for j, depot in enumerate(problem.depots)
        ],
        # Node 1 is the depot, so the tasks are TSPLIB nodes 2..N.
        "tasks": [
            {"id": f"node-{i + 2}", "location": task.tolist()}
            for i, task in enumerate(problem.tasks)
        ],
    }


def _print_errors(source: str, errors: list[dict]) -> None:
    print(f"gnpn solve: invalid request in {source}:", file=sys.stderr)
    for error in errors:
        print(f"  {error['pointer'] or '/'}: {error['detail']}", file=sys.stderr)


def _validation_errors(exc) -> list[dict]:
    return [
        {"pointer": "".join(f"/{part}" for part in error["loc"]), "detail": error["msg"]}
        for error in exc.errors()
    ]


def read_request(args: argparse.Namespace):
    """The validated request (the service's schema), with the command line's overrides."""
    from pydantic import ValidationError

    from .api.schemas import AllocateRequest

    if args.mtsplib:
        source = f"mTSPLib {args.mtsplib}"
        parse = lambda: AllocateRequest.model_validate(  # noqa: E731
            mtsplib_request(args.mtsplib, args.robots)
        )
    else:
        source = "stdin" if str(args.file) == "-" else str(args.file)
        try:
            text = sys.stdin.read() if source == "stdin" else args.file.read_text(encoding="utf-8")
        except OSError as exc:
            print(f"gnpn solve: cannot read {source}: {exc.strerror}", file=sys.stderr)
            return None
        parse = lambda: AllocateRequest.model_validate_json(text)  # noqa: E731
    try:
        request = parse()
    except ValidationError as exc:
        _print_errors(source, _validation_errors(exc))
        return None
    overrides = {}
    if args.time_limit is not None:
        overrides["time_limit_ms"] = args.time_limit
    if args.seed is not None:
        overrides["seed"] = args.seed
    if overrides:
        request = request.model_copy(
            update={"options": request.options.model_copy(update=overrides)}
        )
    return request, source


def format_tours(request, result, allocator_name: str) -> str:
    """Human-readable: one line per robot (its task ids in visiting order), then the summary."""
    id_width = max((len(robot.id) for robot in request.robots), default=0)
    task_ids = [task.id for task in request.tasks]
    lines = [
        f"{len(request.robots)} robots, {len(request.tasks)} tasks, allocator {allocator_name}"
    ]
    for index, robot in enumerate(request.robots):
        route = [task_ids[t] for t in result.solution.routes[index]]
        stops = " -> ".join(["depot", *route, "depot"]) if route else "(idle)"
        lines.append(
            f"  {robot.id:<{id_width}}  length {result.lengths[index]:12.4f}  "
            f"{len(route):4d} tasks  {stops}"
        )
    times = result.timings_ms
    lines.append(
        f"makespan {result.makespan:.4f}  total {result.total_length:.4f}  "
        f"mean {result.mean_length:.4f}  objective {result.objective:.4f}"
    )
    lines.append(
        f"computing times: allocation {times['inference_ms']:.1f} ms, routing "
        f"{times['routing_ms']:.1f} ms, search {times['search_ms']:.1f} ms, total "
        f"{times['total_ms']:.1f} ms"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from .api.errors import ApiError
    from .api.mapping import to_problem, to_response, to_solve_options
    from .api.schemas import ModelInfo
    from .core.errors import GnpnError
    from .factory import build_solver

    loaded = read_request(args)
    if loaded is None:
        return EXIT_INVALID_INPUT
    request, source = loaded
    try:
        problem = to_problem(request)
    except ApiError as exc:
        _print_errors(source, exc.errors or [{"pointer": "", "detail": exc.detail}])
        return EXIT_INVALID_INPUT
    time_limit_ms = request.options.time_limit_ms
    try:
        options = to_solve_options(request, time_limit_ms)
        # The search is only wired in when it may run (it is a separate package).
        solver = build_solver(args.allocator, args.model, refine=time_limit_ms > 0)
        result = solver.solve(problem, options)
    except GnpnError as exc:
        print(f"gnpn solve: {exc.code}: {exc}", file=sys.stderr)
        return EXIT_INVALID_INPUT if isinstance(exc, ValueError) else EXIT_SOLVE_FAILED
    allocator = solver.allocator
    model = ModelInfo(
        name=str(allocator.name),
        # Non-learned allocators have no weights: they are versioned with the service.
        version=str(getattr(allocator, "version", __version__)),
        sha256=str(getattr(allocator, "sha256", "")),
    )
    if args.json:
        response = to_response(request, result, model, queue_ms=0.0)
        print(json.dumps(response.model_dump(mode="json"), indent=2))
    else:
        print(format_tours(request, result, allocator.name))
    return 0
