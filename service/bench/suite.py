"""The quality benchmark end to end: sets x methods, the quality-versus-time curve, plots,
the markdown report and the JSON file."""

from __future__ import annotations

import sys
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from .bounds import BoundCache
from .instances import BenchSet, select_sets, with_count
from .machine import finish_machine_info, machine_info
from .methods import (
    DEFAULT_METHODS,
    DEFAULT_ORTOOLS_INSTANCES,
    DEFAULT_TORCH_THREADS,
    SHIPMENT_METHODS,
    Method,
    MethodContext,
    build_methods,
    parse_methods,
)
from .report import (
    format_seconds,
    json_report,
    markdown_report,
    matrix_comparisons,
    shipment_targets,
    write_json,
)
from .runner import CellSummary, InstanceRecord, run_benchmark, summarize

DEFAULT_CURVE_SET = "uniform-100x10"
DEFAULT_CURVE_BUDGETS_MS = (0, 100, 300, 1000, 3000)
DEFAULT_CURVE_INSTANCES = 20


@dataclass
class SuiteConfig:
    sets: str | None = None  # comma list of set / group names; None: all
    methods: str | None = None  # comma list of method keys; None: DEFAULT_METHODS
    instances: int | None = None  # override the count of every random set
    ortools_instances: int | None = DEFAULT_ORTOOLS_INSTANCES
    refine_instances: int | None = None  # refine rows on the first N instances; None: all
    time_limit_ms: int | None = None  # override every set's refine budget T
    model_path: Path | None = None
    torch_threads: int | None = DEFAULT_TORCH_THREADS
    #: helper search processes of a refine row on idle cores (0: one core per solve, so that
    #: two benchmark streams can share a 2-core machine)
    search_workers: int = 0
    #: OR-Tools rows stop after this many solutions instead of at their time limit (None: at
    #: the time limit); the quality-versus-time curve always runs OR-Tools by time
    ortools_solution_limit: int | None = None
    out_dir: Path = Path("benchmarks/results")
    curve: bool = True
    curve_set: str = DEFAULT_CURVE_SET
    curve_instances: int = DEFAULT_CURVE_INSTANCES
    curve_budgets_ms: tuple[int, ...] = DEFAULT_CURVE_BUDGETS_MS
    plots: bool = True
    progress: bool = True
    command: str = "gnpn bench"
    #: certified lower bounds per instance (service/bench/bounds.py) and the gaps to them
    bounds: bool = True
    #: where they are cached between runs (None: ``bounds.json`` in ``out_dir``)
    bounds_cache: Path | None = None


def quick_config(**overrides: Any) -> SuiteConfig:
    """A small subset that runs in well under two minutes: 5 instances of (50, 5) and (100, 10),
    eil51, 100 ms budgets, a 3-instance curve."""
    methods = ",".join(k for k in DEFAULT_METHODS if k != "gnpn-refine100")  # T is 100 ms here
    config = SuiteConfig(
        sets="uniform-50x5,uniform-100x10,mtsplib-eil51",
        methods=methods,
        instances=5,
        ortools_instances=5,
        time_limit_ms=100,
        out_dir=Path("benchmarks/results/quick"),
        curve_set="uniform-50x5",
        curve_instances=3,
        curve_budgets_ms=(0, 50, 100, 200),
    )
    for key, value in overrides.items():
        if value is not None:
            setattr(config, key, value)
    return config


def estimated_seconds(sets: list[BenchSet], methods: list[Method]) -> float:
    """A lower bound on the run's wall time: the time limits alone."""
    return sum(
        method.instances(s) * method.time_limit_ms(s) / 1000 for s in sets for method in methods
    )


def run_curve(
    config: SuiteConfig, context: MethodContext
) -> tuple[dict[str, Any], list[InstanceRecord]]:
    """Refine at each budget next to OR-Tools at the same budgets, on one set: from the
    policy's allocation alone, from the sweep / nearest depot alone, and as served (both)."""
    bench_set = with_count(select_sets(config.curve_set)[0], config.curve_instances)
    try:
        context.policy()
        family = "gnpn"
    except LookupError:
        family = "baseline"  # no checkpoint: the curve still shows what search and time buy
    families = {"gnpn": "gnPN + refine", "baseline": "sweep / nearest depot + refine"}
    if family == "gnpn":
        families["gnpn-served"] = "gnPN as served (policy and sweep starts) + refine"
    else:
        families.pop("gnpn")
    keys = [
        name if b == 0 else f"{name}-refine{b}"
        for name in families
        for b in config.curve_budgets_ms
    ]
    keys += [f"ortools{b}" for b in config.curve_budgets_ms if b > 0]
    # The curve's few instances all get OR-Tools; the policy is shared, not loaded again.
    curve_context = replace(context, ortools_instances=None, ortools_solution_limit=None)
    methods, skipped = build_methods(parse_methods(",".join(keys)), curve_context)
    records = run_benchmark([bench_set], methods, progress=config.progress)
    points = []
    for method in methods:
        rows = [r for r in records if r.method == method.key]
        solved = [r for r in rows if r.solved]
        spec = method.spec
        name = spec.family + ("-served" if spec.served else "")
        series = "OR-Tools" if spec.family == "ortools" else families[name]
        points.append(
            {
                "series": series,
                "method": method.key,
                "budget_ms": method.time_limit_ms(bench_set),
                "attempted": len(rows),
                "solved": len(solved),
                "mean_max_length": float(np.mean([r.max_length for r in solved]))
                if solved
                else None,
                "mean_total_length": (
                    float(np.mean([r.total_length for r in solved])) if solved else None
                ),
                "mean_seconds": float(np.mean([r.seconds for r in rows])),
            }
        )
    curve = {
        "set": bench_set.name,
        "seed": bench_set.seed,
        "instances": bench_set.count,
        "budgets_ms": list(config.curve_budgets_ms),
        "allocator": family,
        "points": points,
        "skipped": skipped,
        # Kept apart from the main table's rows: the same set and keys can appear in both.
        "records": [asdict(r) for r in records],
    }
    return curve, records


def _route_panels(
    sets: list[BenchSet],
    methods: list[Method],
    records: list[InstanceRecord],
    cells_by_key: dict[tuple[str, str], CellSummary],
) -> list[list[dict[str, Any]]]:
    panels = []
    # the paper's Figure 7 maps (m = 5): one row of drawings each
    for bench_set in (s for s in sets if s.group == "mtsplib" and s.num_robots == 5):
        problem = bench_set.problems()[0]
        row = []
        for method in methods:
            record = next(
                (
                    r
                    for r in records
                    if r.set == bench_set.name and r.method == method.key and r.routes is not None
                ),
                None,
            )
            if record is None:
                continue
            cell = cells_by_key[(bench_set.name, method.key)]
            known = (
                f" ({cell.gap_best_known * 100:+.1f}% vs best known)"
                if cell.gap_best_known is not None
                else ""
            )
            row.append(
                {
                    "problem": problem,
                    "routes": record.routes,
                    "title": (
                        f"{bench_set.name.removeprefix('mtsplib-')}: {method.label(bench_set)}"
                        f"\nmax tour {record.max_length:.1f}{known}"
                    ),
                }
            )
        if row:
            panels.append(row)
    return panels


#: Rows drawn on the aisle graph, in order of preference (the first one the run has).
WAREHOUSE_DRAWN_METHODS = ("gnpn-refine", "gnpn", "nearest-depot-refine", "nearest-depot")


def _warehouse_panels(
    sets: list[BenchSet], methods: list[Method], records: list[InstanceRecord]
) -> list[dict[str, Any]]:
    """Instance 0 of the smallest two-way and one-way warehouse sets, drawn with the first row
    of ``WAREHOUSE_DRAWN_METHODS`` that ran (else the first row with routes)."""
    panels = []
    keys = [m.key for m in methods]
    by_key = {m.key: m for m in methods}
    for layout in ("warehouse", "warehouse-oneway"):
        chosen = sorted(
            (s for s in sets if s.layout == layout), key=lambda s: (s.num_tasks, s.num_robots)
        )
        if not chosen:
            continue
        bench_set = chosen[0]
        rows = {
            r.method: r
            for r in records
            if r.set == bench_set.name and r.instance == 0 and r.routes is not None
        }
        preferred = [k for k in WAREHOUSE_DRAWN_METHODS if k in rows]
        key = preferred[0] if preferred else next((k for k in keys if k in rows), None)
        if key is None:
            continue
        record = rows[key]
        problem, site = with_count(bench_set, 1).warehouses()[0]
        panels.append(
            {
                "problem": problem,
                "site": site,
                "routes": record.routes,
                "title": (
                    f"{bench_set.name} instance 0: {by_key[key].label(bench_set)}\n"
                    f"max tour {_length_text(record.max_length)} "
                    f"along the aisles, total {_length_text(record.total_length)}"
                ),
            }
        )
    return panels


def _length_text(value: float | None) -> str:
    return "—" if value is None else f"{value:.1f}"


def run_suite(config: SuiteConfig) -> dict[str, Any]:
    """Run everything the config asks for and write the report files; returns the JSON data."""
    sets = select_sets(config.sets, config.instances)
    if config.time_limit_ms is not None:  # the set carries its budget T into every label
        sets = [replace(s, time_limit_ms=config.time_limit_ms) for s in sets]
    context = MethodContext(
        config.model_path,
        config.ortools_instances,
        torch_threads=config.torch_threads,
        refine_instances=config.refine_instances,
        search_workers=config.search_workers,
        ortools_solution_limit=config.ortools_solution_limit,
    )
    machine = machine_info()
    # The shipment sets alone: their own rows (fast path, refine at T, OR-Tools at T and 10 T)
    # and no quality-versus-time curve (it runs on a plain set) unless they are asked for.
    shipments_only = bool(sets) and all(s.group == "shipments" for s in sets)
    keys = config.methods or (",".join(SHIPMENT_METHODS) if shipments_only else None)
    if shipments_only and config.curve_set == DEFAULT_CURVE_SET:
        config.curve = False
    methods, skipped = build_methods(parse_methods(keys), context)
    for key, reason in skipped:
        print(f"gnpn bench: skipping {key}: {reason}", file=sys.stderr)
    if not methods:
        raise SystemExit("gnpn bench: no method can run (see the reasons above)")
    print(
        f"gnpn bench: {len(sets)} sets x {len(methods)} methods; time limits alone need "
        f"{format_seconds(estimated_seconds(sets, methods))}",
        file=sys.stderr,
    )

    bounds = None
    if config.bounds:
        bounds = BoundCache(config.bounds_cache or config.out_dir / "bounds.json")
    records = run_benchmark(sets, methods, progress=config.progress, bounds=bounds)
    cells = summarize(sets, methods, records)
    curve = run_curve(config, context)[0] if config.curve else None
    finish_machine_info(machine)

    config.out_dir.mkdir(parents=True, exist_ok=True)
    plots: list[str] = []
    if config.plots:
        from .plots import curve_figure, route_figure

        panels = _route_panels(sets, methods, records, {(c.set, c.method): c for c in cells})
        if panels:
            plots.append(str(route_figure(config.out_dir / "mtsplib-routes.png", panels)))
        aisle_panels = _warehouse_panels(sets, methods, records)
        if aisle_panels:
            from .plots import warehouse_figure

            target = config.out_dir / "warehouse-routes.png"
            plots.append(str(warehouse_figure(target, aisle_panels)))
        if curve and curve["points"]:
            plots.append(str(curve_figure(config.out_dir / "quality-vs-time.png", curve)))

    comparisons = matrix_comparisons(sets, methods, records)
    targets = shipment_targets(sets, methods, records)
    markdown = markdown_report(
        comparisons=comparisons,
        model_path=config.model_path,
        command=config.command,
        machine=machine,
        sets=sets,
        methods=methods,
        skipped=skipped,
        cells=cells,
        curve=curve,
        plots=plots,
        shipment_targets=targets,
    )
    (config.out_dir / "bench.md").write_text(markdown)
    settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(config).items()}
    data = json_report(
        comparisons=comparisons,
        command=config.command,
        machine=machine,
        config=settings,
        sets=sets,
        methods=methods,
        skipped=skipped,
        cells=cells,
        records=records,
        curve=curve,
        shipment_targets=targets,
    )
    write_json(config.out_dir / "bench.json", data, compact=True)
    print(markdown)
    print(
        f"gnpn bench: wrote {config.out_dir / 'bench.md'}, {config.out_dir / 'bench.json'}"
        + "".join(f", {p}" for p in plots),
        file=sys.stderr,
    )
    return data
