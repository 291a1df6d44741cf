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
    parser.add_argument(
        "--plot",
        type=Path,
        metavar="OUT.png",
        help="also draw the routes to this image (.png, .svg or .pdf; needs matplotlib, "
        "in the dev and bench extras)",
    )
    parser.add_argument(
        "--params", type=Path, help="TOML file of search and LKH parameters ([search], [lkh])"
    )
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


def _matplotlib_missing() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return True
    return False


def plot_routes(path: Path, request, result, allocator_name: str) -> Path:
    """The route viewer's picture, offline: depots (squares), robot starts and ends when the
    request has them, tasks, each route in its colour with arrows for the direction of travel,
    the longest route highlighted, the makespan in the title. matplotlib is imported only here
    (Agg backend: files, never a display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.lines import Line2D

    tasks = np.array([task.location for task in request.tasks], dtype=float).reshape(-1, 2)
    robots = request.robots
    lengths = [float(length) for length in result.lengths]
    longest = int(np.argmax(lengths)) if lengths else -1
    palette = plt.get_cmap("tab10")

    def colour(j: int):
        if len(robots) <= 10:
            return palette(j)
        return matplotlib.colors.hsv_to_rgb(((j * 0.618034) % 1.0, 0.75, 0.55 + 0.15 * (j % 3)))

    line = float(np.clip(40 / np.sqrt(len(tasks) + 1), 0.5, 1.6))
    figure, axis = plt.subplots(figsize=(9.0, 8.0))
    everything = [tasks, np.array([robot.depot for robot in robots], dtype=float)]
    arrows: list[tuple[np.ndarray, np.ndarray, tuple]] = []
    starts, ends = [], []
    for j in [k for k in range(len(robots)) if k != longest] + [longest] * (longest >= 0):
        robot = robots[j]
        start = getattr(robot, "start", None) or robot.depot  # future fields, drawn when given
        end = getattr(robot, "end", None) or robot.depot
        if getattr(robot, "start", None):
            starts.append(start)
        if getattr(robot, "end", None):
            ends.append(end)
        tour = np.vstack([start, tasks[list(result.solution.routes[j])], end]).astype(float)
        everything.append(tour)
        is_longest = j == longest
        if is_longest and len(tour) > 2:
            axis.plot(
                tour[:, 0],
                tour[:, 1],
                color="#f59e0b",
                linewidth=line * 6,
                alpha=0.35,
                solid_capstyle="round",
                solid_joinstyle="round",
                zorder=2,
            )
        axis.plot(
            tour[:, 0],
            tour[:, 1],
            color=colour(j),
            linewidth=line * (2 if is_longest else 1),
            alpha=1.0 if is_longest else 0.85,
            zorder=3 if is_longest else 2,
        )
        legs = np.diff(tour, axis=0)
        arrows.append((tour[:-1] + legs / 2, legs, colour(j)))
    points = np.vstack(everything)
    span = float(np.ptp(points, axis=0).max()) or 1.0
    # One arrow head per leg (legs too short to read are skipped), all in one quiver call.
    head_xy: list[np.ndarray] = []
    head_uv: list[np.ndarray] = []
    colours: list = []
    for middle, leg, c in arrows:
        keep = np.hypot(leg[:, 0], leg[:, 1]) > 0.03 * span
        head_xy.append(middle[keep])
        head_uv.append(leg[keep] / np.hypot(leg[keep, 0], leg[keep, 1])[:, None])
        colours += [c] * int(keep.sum())
    if colours:
        every = max(1, len(colours) // 1500)  # a readable number of heads on big maps
        xy, uv = np.vstack(head_xy)[::every], np.vstack(head_uv)[::every]
        colours = colours[::every]
        size = float(np.clip(0.9 / np.sqrt(len(tasks) + 1), 0.06, 0.11))
        axis.quiver(
            xy[:, 0],
            xy[:, 1],
            uv[:, 0],
            uv[:, 1],
            color=colours,
            angles="xy",
            pivot="middle",
            scale_units="inches",
            scale=1 / size,
            width=0.0035,
            headwidth=4.5,
            headlength=5,
            headaxislength=4.5,
            zorder=4,
        )
    if len(tasks):
        axis.scatter(
            tasks[:, 0],
            tasks[:, 1],
            s=float(np.clip(900 / (len(tasks) + 1), 3, 22)),
            color="#1e293b",
            edgecolors="white",
            linewidths=0.4,
            zorder=5,
        )
    depots = np.unique(np.array([robot.depot for robot in robots], dtype=float), axis=0)
    axis.scatter(
        depots[:, 0],
        depots[:, 1],
        marker="s",
        s=60,
        color="#111827",
        edgecolors="white",
        linewidths=1.0,
        zorder=6,
    )
    handles = [
        Line2D([], [], marker="o", linestyle="", color="#1e293b", label="task"),
        Line2D([], [], marker="s", linestyle="", color="#111827", label="depot"),
    ]
    for marks, marker, tint, label in (
        (starts, "o", "#059669", "start"),
        (ends, "D", "#dc2626", "end"),
    ):
        if marks:
            xy = np.array(marks, dtype=float)
            axis.scatter(
                xy[:, 0], xy[:, 1], marker=marker, s=50, color=tint, edgecolors="white", zorder=6
            )
            handles.append(Line2D([], [], marker=marker, linestyle="", color=tint, label=label))
    if longest >= 0:
        handles.append(
            Line2D(
                [],
                [],
                color="#f59e0b",
                linewidth=5,
                alpha=0.6,
                label=f"longest route ({robots[longest].id})",
            )
        )
    axis.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False
    )
    axis.set_aspect("equal")
    axis.grid(True, color="#e2e8f0", linewidth=0.6)
    axis.set_axisbelow(True)
    axis.tick_params(labelsize=8, colors="#64748b")
    for spine in axis.spines.values():
        spine.set_color("#cbd5e1")
    axis.set_title(
        f"makespan {result.makespan:.4f}  ·  {len(robots)} robots, {len(tasks)} tasks  ·  "
        f"{allocator_name}",
        fontsize=11,
    )
    figure.tight_layout()
    figure.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(figure)
    return path


def run(args: argparse.Namespace) -> int:
    from .api.errors import ApiError
    from .api.mapping import to_problem, to_response, to_solve_options
    from .api.schemas import ModelInfo
    from .core.errors import GnpnError
    from .factory import build_solver
    from .solve_params import SolveParams

    loaded = read_request(args)
    if loaded is None:
        return EXIT_INVALID_INPUT
    request, source = loaded
    if args.plot is not None and _matplotlib_missing():
        print(
            "gnpn solve: --plot needs matplotlib: pip install -e '.[dev]' (or the bench extra)",
            file=sys.stderr,
        )
        return EXIT_INVALID_INPUT
    try:
        problem = to_problem(request)
    except ApiError as exc:
        _print_errors(source, exc.errors or [{"pointer": "", "detail": exc.detail}])
        return EXIT_INVALID_INPUT
    time_limit_ms = request.options.time_limit_ms
    try:
        options = to_solve_options(request, time_limit_ms)
        # The search is only wired in when it may run (it is a separate package).
        params = SolveParams.from_toml(args.params) if args.params else SolveParams()
        solver = build_solver(args.allocator, args.model, refine=time_limit_ms > 0, params=params)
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
    if args.plot is not None:
        plot_routes(args.plot, request, result, str(allocator.name))
        print(f"routes drawn to {args.plot}", file=sys.stderr)
    return 0
