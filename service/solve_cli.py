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


def _route_ends(robot) -> tuple[str, str | None]:
    """How a robot's route begins and ends in the text output: at its ``depot``, its own
    ``start`` or ``end``, or (``None``) at its last task for an open tour."""
    starts_elsewhere = (robot.start is not None and robot.start != robot.depot) or (
        robot.start_index is not None and robot.start_index != robot.depot_index
    )
    start = "start" if starts_elsewhere else "depot"
    if robot.open_tour:
        return start, None
    if (robot.end is not None and robot.end != robot.depot) or (
        robot.end_index is not None and robot.end_index != robot.depot_index
    ):
        return start, "end"
    has_depot = robot.depot is not None or robot.depot_index is not None
    return start, "depot" if has_depot else "start"


def format_tours(request, response, timings: dict, allocator_name: str) -> str:
    """Human-readable: one line per robot (its length, duration and task ids in visiting
    order), the tasks left out with their reasons, then the summary."""
    id_width = max((len(robot.id) for robot in request.robots), default=0)
    lines = [
        f"{len(request.robots)} robots, {len(request.tasks)} tasks"
        + (f", {len(request.shipments)} shipments" if request.shipments else "")
        + f", allocator {allocator_name}"
    ]
    for robot, route in zip(request.robots, response.routes):
        start, end = _route_ends(robot)
        # with shipments or loads every stop is in steps (a shipment's as "pickup:id" ...)
        visits = (
            [s.id if s.type == "task" else f"{s.type}:{s.id}" for s in route.steps]
            if route.steps
            else route.task_ids
        )
        stops = [start, *visits, *([end] if end else [])]
        path = " -> ".join(stops) + ("" if end else " (open tour)") if visits else "(idle)"
        count = f"{len(visits):4d} stops" if route.steps else f"{len(route.task_ids):4d} tasks"
        lines.append(
            f"  {robot.id:<{id_width}}  length {route.length:12.4f}  duration "
            f"{route.duration:12.4f}  {count}  {path}"
        )
    if response.unassigned:
        what = "(tasks and shipments)" if request.shipments else "tasks"
        lines.append(f"unassigned: {len(response.unassigned)} {what}")
        lines += _unassigned_lines([entry.model_dump() for entry in response.unassigned])
    summary = response.summary
    lines.append(
        f"makespan {summary.makespan:.4f}  total {summary.total_length:.4f}  "
        f"mean {summary.mean_length:.4f}  total duration {summary.total_duration:.4f}  "
        f"objective {summary.objective:.4f}"
    )
    lines.append(
        f"computing times: allocation {timings['inference_ms']:.1f} ms, routing "
        f"{timings['routing_ms']:.1f} ms, search {timings['search_ms']:.1f} ms, total "
        f"{timings['total_ms']:.1f} ms"
    )
    return "\n".join(lines)


def _unassigned_lines(entries: list[dict]) -> list[str]:
    """One line per left-out task: ``  <task id>  <code>  <detail>``."""
    width = max((len(entry["task_id"]) for entry in entries), default=0)
    return [f"  {e['task_id']:<{width}}  {e['code']}  {e['detail']}" for e in entries]


def _has_coordinates(request) -> bool:
    """Every point the picture needs is in the request (a matrix-only request has none)."""
    robots_placed = all(
        (robot.depot is not None or robot.start is not None)
        and (robot.start is not None or robot.start_index in (None, robot.depot_index))
        and (robot.end is not None or robot.end_index in (None, robot.depot_index))
        for robot in request.robots
    )
    return robots_placed and all(task.location is not None for task in request.tasks)


def _matplotlib_missing() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return True
    return False


def _plot_points(robot) -> tuple[list[float], list[float] | None]:
    """Where a robot's route starts and ends on the map (end ``None``: an open tour, which
    ends at its last task)."""
    start = robot.start if robot.start is not None else robot.depot
    if robot.open_tour:
        return start, None
    return start, robot.end if robot.end is not None else (robot.depot or start)


def plot_routes(path: Path, request, result, allocator_name: str) -> Path:
    """The route viewer's picture, offline: depots (squares: a robot starting and ending at one
    point), starts (circles) and ends (diamonds) where a robot ends elsewhere than it starts,
    tasks (left-out ones as crosses), each route in its colour with arrows for the direction of
    travel, the longest route (by duration) highlighted, the makespan in the title. matplotlib
    is imported only here (Agg backend: files, never a display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.lines import Line2D

    tasks = np.array([task.location for task in request.tasks], dtype=float).reshape(-1, 2)
    robots = request.robots
    durations = [float(duration) for duration in result.durations]
    longest = int(np.argmax(durations)) if durations else -1
    palette = plt.get_cmap("tab10")

    def colour(j: int):
        if len(robots) <= 10:
            return palette(j)
        return matplotlib.colors.hsv_to_rgb(((j * 0.618034) % 1.0, 0.75, 0.55 + 0.15 * (j % 3)))

    line = float(np.clip(40 / np.sqrt(len(tasks) + 1), 0.5, 1.6))
    figure, axis = plt.subplots(figsize=(9.0, 8.0))
    everything = [tasks]
    arrows: list[tuple[np.ndarray, np.ndarray, tuple]] = []
    depots, starts, ends = [], [], []
    for j in [k for k in range(len(robots)) if k != longest] + [longest] * (longest >= 0):
        start, end = _plot_points(robots[j])
        if end == start:
            depots.append(start)
        else:
            starts.append(start)
            if end is not None:
                ends.append(end)
        stops = [start, *tasks[list(result.solution.routes[j])], *([end] if end else [])]
        tour = np.array(stops, dtype=float).reshape(-1, 2)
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
    left_out = np.zeros(len(tasks), dtype=bool)
    left_out[[entry.task for entry in result.unassigned]] = True
    if len(tasks):
        axis.scatter(
            tasks[~left_out, 0],
            tasks[~left_out, 1],
            s=float(np.clip(900 / (len(tasks) + 1), 3, 22)),
            color="#1e293b",
            edgecolors="white",
            linewidths=0.4,
            zorder=5,
        )
    handles = [Line2D([], [], marker="o", linestyle="", color="#1e293b", label="task")]
    if left_out.any():
        axis.scatter(
            tasks[left_out, 0], tasks[left_out, 1], marker="x", s=40, color="#b91c1c", zorder=5
        )
        handles.append(
            Line2D([], [], marker="x", linestyle="", color="#b91c1c", label="unassigned task")
        )
    if depots:
        xy = np.unique(np.array(depots, dtype=float), axis=0)
        axis.scatter(
            xy[:, 0],
            xy[:, 1],
            marker="s",
            s=60,
            color="#111827",
            edgecolors="white",
            linewidths=1.0,
            zorder=6,
        )
        handles.append(Line2D([], [], marker="s", linestyle="", color="#111827", label="depot"))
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
    from .api.mapping import to_problem, to_response, to_solve_options, unassigned_tasks
    from .api.schemas import ModelInfo
    from .core.errors import GnpnError, InfeasibleError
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
    if args.plot is not None and not _has_coordinates(request):
        print(
            "gnpn solve: --plot needs coordinates: every robot's depot or start (and its start "
            "and end where start_index or end_index place them elsewhere) and every task's "
            "location",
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
    except InfeasibleError as exc:
        entries = unassigned_tasks(request, exc.unassigned)
        # a shipment is one item (its two stops are two of the problem's nodes)
        items = len(request.tasks) + len(request.shipments)
        what = "tasks and shipments" if request.shipments else "tasks"
        print(
            f"gnpn solve: infeasible: {len(entries)} of {items} {what} cannot be "
            "served and options.allow_unassigned is false:",
            file=sys.stderr,
        )
        print("\n".join(_unassigned_lines(entries)), file=sys.stderr)
        return EXIT_INVALID_INPUT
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
    response = to_response(request, result, model, queue_ms=0.0)
    if args.json:
        print(json.dumps(response.model_dump(mode="json", exclude_unset=True), indent=2))
    else:
        print(format_tours(request, response, result.timings_ms, allocator.name))
    if args.plot is not None:
        plot_routes(args.plot, request, result, str(allocator.name))
        print(f"routes drawn to {args.plot}", file=sys.stderr)
    return 0
