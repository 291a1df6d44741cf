"""Markdown tables and the JSON file of a benchmark run (written in one place)."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from .constrained_sets import FEASIBLE_PLAN
from .instances import GROUPS, BenchSet
from .methods import Method, format_limit
from .published import APPROACHES, SOURCE, published_for
from .runner import CellSummary, InstanceRecord

SCHEMA_VERSION = 1

_GROUP_TITLES = {
    "protocol": "Paper protocol: single depot, depot and tasks uniform in the unit square",
    "large": "Beyond the paper: more tasks and robots (single depot, uniform tasks)",
    "fleets": "Fleets and layouts: one depot per robot (multi), mixed fleets, clustered tasks",
    "mtsplib": "mTSPLib maps (m = 5; -m2, -m3, -m7: that many robots), against the best known "
    "max tour length (sources: service/core/data/mtsplib/best_known.json)",
    "matrix": "Travel-cost matrices: warehouses (shortest paths along the aisles; one-way "
    "aisles make them asymmetric) and uniform instances given only as a Euclidean matrix",
    "constrained": "Real fleets: speeds, service times, a range limit, open tours, chargers as "
    "route ends, skills (uniform tasks, single depot)",
    "windows": "Time windows and shifts: the window families (narrow, wide, shifts, mixed) on "
    "uniform and warehouse instances, every plan re-timed by the validator",
    "shipments": "Deliveries: pickup-and-drop shipments (one tote each) with what a robot can "
    "carry, every plan's loads, pairs and order re-read from the request body by the validator",
}

#: The comparisons the matrix sets are run for: (what, row A, layout prefix of A's sets or None
#: for every matrix set, row B, B's set (None: A's set; a layout: A's instances in that
#: coordinate set), target on mean A / mean B - 1 or None for a measurement).
MATRIX_COMPARISONS: tuple[tuple[str, str, str | None, str, str | None, float | None], ...] = (
    ("refine ≤ OR-Tools 10×T", "gnpn-refine", None, "ortools-10x", None, 0.0),
    ("gnPN fast path ≤ nearest depot + LKH", "gnpn", "warehouse", "nearest-depot", None, 0.0),
    (
        "served fast path ≤ nearest depot + LKH",
        "gnpn-served",
        "warehouse",
        "nearest-depot",
        None,
        0.0,
    ),
    (
        "served refine ≤ OR-Tools 10×T",
        "gnpn-served-refine",
        None,
        "ortools-10x",
        None,
        0.0,
    ),
    ("refine vs nearest depot + refine", "gnpn-refine", None, "nearest-depot-refine", None, None),
    (
        "served refine vs nearest depot + refine",
        "gnpn-served-refine",
        None,
        "nearest-depot-refine",
        None,
        None,
    ),
    ("refine vs OR-Tools T", "gnpn-refine", None, "ortools", None, None),
    ("MDS vs true coordinates, fast path", "gnpn-mds", "warehouse", "gnpn", None, None),
    ("MDS vs true coordinates, refine", "gnpn-mds-refine", "warehouse", "gnpn-refine", None, None),
    ("matrix only vs coordinates, fast path", "gnpn", "euclid-matrix", "gnpn", "uniform", 0.01),
    (
        "matrix only vs coordinates, refine",
        "gnpn-refine",
        "euclid-matrix",
        "gnpn-refine",
        "uniform",
        0.01,
    ),
)


def _table_head(header: list[str]) -> list[str]:
    """A markdown table's header row and separator."""
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]


def format_seconds(seconds: float) -> str:
    if seconds < 1.0:
        return f"{seconds * 1e3:.1f} ms"
    return f"{seconds:.2f} s"


def _gap(value: float | None) -> str:
    return "—" if value is None else f"{value * 100:+.1f}%"


def _length(value: float | None) -> str:
    if value is None:
        return "—"
    return f"{value:.3f}" if abs(value) < 100 else f"{value:.1f}"


def _published_approach(method: Method) -> str | None:
    """The paper's approach that a row of ours reproduces, if any."""
    spec = method.spec
    if spec.family == "ortools":
        return "OR-Tools"
    if spec.family == "gnpn" and not spec.samples and not spec.refine:
        return "gnPN"
    return None


def _subset_mark(cell: CellSummary, bench_set: BenchSet) -> str:
    return " †" if bench_set.group != "mtsplib" and cell.attempted < bench_set.count else ""


def _failed_mark(cell: CellSummary) -> str:
    """The flag of a cell with answers the independent validator refused."""
    return f" · **✗ {cell.failed}/{cell.checked} failed validation**" if cell.failed else ""


def _bound_gap(cell: CellSummary) -> str:
    """The gap of the mean makespan to the mean certified lower bound."""
    return "—" if cell.gap_bound is None else f"{cell.gap_bound * 100:.1f}%"


def _cell_text(cell: CellSummary) -> str:
    if cell.solved == 0:
        return f"no solution in time (0/{cell.attempted})"
    text = (
        f"{_length(cell.mean_max_length)} · {_gap(cell.gap)} · {format_seconds(cell.mean_seconds)}"
    )
    if cell.gap_bound is not None:
        text += f" · {_bound_gap(cell)} above bound"
    if cell.solved < cell.attempted:
        text += f" ({cell.solved}/{cell.attempted} solved)"
    return text + _failed_mark(cell)


def _constrained_cell_text(cell: CellSummary) -> str:
    """Mean makespan (durations) · gap · unassigned tasks · mean time, and any failure."""
    if cell.solved == 0:
        return f"no solution in time (0/{cell.attempted})"
    text = (
        f"{_length(cell.mean_makespan)} · {_gap(cell.gap)} · {cell.unassigned} unassigned · "
        f"{format_seconds(cell.mean_seconds)}"
    )
    if cell.solved < cell.attempted:
        text += f" ({cell.solved}/{cell.attempted} solved)"
    return text + _failed_mark(cell)


def headline_table(
    group: str,
    sets: list[BenchSet],
    methods: list[Method],
    cells: dict[tuple[str, str], CellSummary],
) -> list[str]:
    """Rows = methods, columns = sets; each cell: mean max tour · gap · mean time."""
    chosen = [s for s in sets if s.group == group]
    if not chosen:
        return []
    names = {s.name for s in chosen}
    lines = [f"## {_GROUP_TITLES[group]}", ""]
    if group == "constrained":
        lines.append(
            "Each cell: mean makespan (the longest route duration: travel / speed + service "
            "times) · gap to the best answer any row found on the same instances · tasks left "
            "unassigned, summed over the instances · mean time per instance."
        )
    elif group == "shipments":
        lines.append(
            "Each cell: mean makespan (the longest route duration; with windows the latest end "
            "time) · gap to the best answer any row found on the same instances · shipments "
            "left unassigned, summed over the instances · mean time per instance."
        )
    elif group == "windows":
        lines.append(
            "Each cell: mean makespan (the latest end time, waiting included, from the plan's "
            "time 0) · gap to the best answer any row found on the same instances · tasks left "
            "unassigned, summed over the instances · mean time per instance."
        )
    else:
        bounded = any(c.gap_bound is not None for (name, _), c in cells.items() if name in names)
        lines.append(
            "Each cell: mean max tour length · gap to the best answer any row found on the "
            "same instances · mean time per instance"
            + (
                " · gap to the certified lower bound (mean max tour / mean bound − 1 on the "
                "same instances; service/bench/bounds.py)."
                if bounded
                else "."
            )
        )
    lines.append("")
    subset_rows = False
    for title, block in _size_blocks(group, chosen):
        if title:
            lines += [f"**{title}**", ""]
        header = ["method"] + [s.name.removeprefix("mtsplib-") for s in block]
        lines += _table_head(header)
        for method in methods:
            row = [method.label()]
            for s in block:
                cell = cells.get((s.name, method.key))
                if cell is None:
                    row.append("")
                    continue
                mark = _subset_mark(cell, s)
                subset_rows |= bool(mark)
                text = _constrained_cell_text(cell) if s.rules_may_leave_tasks else _cell_text(cell)
                if s.group == "mtsplib" and cell.gap_best_known is not None:
                    text += f" · {_gap(cell.gap_best_known)} vs best known"
                row.append(text + mark)
            lines.append("| " + " | ".join(row) + " |")
        if group == "mtsplib":
            lines.append(
                "| best known | " + " | ".join(_length(s.best_known) for s in block) + " |"
            )
        bound_row = _bound_row(block, methods, cells)
        if bound_row:
            lines.append(bound_row)
        if title:
            lines.append("")
    if group == "protocol":
        for approach in APPROACHES:
            values = [published_for(s.num_tasks, s.num_robots).get(approach) for s in chosen]
            if any(values):
                lines.append(
                    f"| {approach} (published) | "
                    + " | ".join(f"{v[0]:.3f} · {v[1]:g} s" if v else "—" for v in values)
                    + " |"
                )
    if lines[-1]:
        lines.append("")
    lines += _footnotes(group, chosen, subset_rows)
    return lines


def _bound_row(
    block: list[BenchSet], methods: list[Method], cells: dict[tuple[str, str], CellSummary]
) -> str | None:
    """The mean certified lower bound of each set, over the instances of its widest row."""
    values = []
    for s in block:
        rows = [cells.get((s.name, m.key)) for m in methods]
        bounded = [c for c in rows if c is not None and c.mean_bound is not None]
        widest = max(bounded, key=lambda c: c.solved, default=None)
        values.append(
            "—" if widest is None else f"{_length(widest.mean_bound)} ({widest.solved} inst.)"
        )
    if all(v == "—" for v in values):
        return None
    return "| certified lower bound (mean) | " + " | ".join(values) + " |"


def _size_blocks(group: str, chosen: list[BenchSet]) -> list[tuple[str | None, list[BenchSet]]]:
    """The constrained group gets one table per size (columns: the kinds), mTSPLib one per
    robot count (columns: the maps); others one table."""
    if group == "mtsplib":
        counts = dict.fromkeys(s.num_robots for s in chosen)
        if len(counts) == 1:
            return [(None, chosen)]
        return [(f"m = {m}", [s for s in chosen if s.num_robots == m]) for m in counts]
    if group == "windows":
        bases = dict.fromkeys(s.base for s in chosen)
        return [(f"on {base}", [s for s in chosen if s.base == base]) for base in bases]
    if group not in ("constrained", "shipments"):
        return [(None, chosen)]
    sizes = dict.fromkeys((s.num_tasks, s.num_robots) for s in chosen)
    return [
        (f"n = {n}, m = {m}", [s for s in chosen if (s.num_tasks, s.num_robots) == (n, m)])
        for n, m in sizes
    ]


def _footnotes(group: str, chosen: list[BenchSet], subset_rows: bool) -> list[str]:
    notes = []
    budgets = sorted({s.time_limit_ms for s in chosen})
    per_budget = []
    for budget in budgets:
        names = ", ".join(
            s.name.removeprefix("mtsplib-") for s in chosen if s.time_limit_ms == budget
        )
        per_budget.append(f"{format_limit(budget)} ({names})")
    notes.append("T = the refine budget per instance: " + "; ".join(per_budget) + ".")
    if subset_rows:
        notes.append(
            "† run on the first instances of the set only (OR-Tools is slow); its gap is "
            "to the best answer found on those same instances."
        )
    if group == "protocol":
        notes.append(f"Published rows: {SOURCE}; they are references, not part of the gaps.")
    if group == "constrained":
        notes.append(
            "Every row solves with the set's rules: the allocator rows through the service's "
            "Solver (with limits or skills each proposal is repaired and an insertion "
            "construction competes; sweep / nearest depot is thus a constraint-aware "
            "non-learned row), OR-Tools with the same speeds, service times, limits, ends and "
            "skills in its model. Gaps compare the answers that serve every task and pass the "
            "validator; an answer that leaves tasks out is in the mean makespan but not in "
            "the gap."
        )
    if group == "windows":
        notes.append(
            "Every window was drawn around a reference plan's own service start, so every "
            "instance has a plan that serves every task (service/bench/window_sets.py). Every "
            "row solves with the windows and shifts: the service's rows through its Solver, "
            "OR-Tools with a time dimension (windows as cumul ranges, waiting as slack, shifts "
            "on the start and end cumuls, the makespan as the global span cost). The validator "
            "re-times every plan from the raw windows; gaps compare the answers that serve "
            "every task and pass it. An OR-Tools row with no first solution within its limit "
            "counts as not solved."
        )
    if group == "shipments":
        notes.append(
            "Every set's requests are built as request bodies and parsed by the API "
            "(service/bench/shipment_sets.py); every family has a plan that serves every "
            "shipment (capacity 1 serves them one at a time; the window set's windows were drawn "
            "around such a plan), so the target is 0 unassigned. The service's rows solve "
            "through its Solver; OR-Tools with pickup-and-delivery pairs (same vehicle, pickup "
            "first), one capacity dimension per load dimension, the windows in its time "
            "dimension and the makespan as its global span cost. Every answer is checked twice: "
            "lengths, durations and windows from the problem's raw data, loads, pairs and order "
            "from the request body. Gaps compare the answers that serve every shipment and pass."
        )
    if group == "matrix":
        notes.append(
            "Every length is the matrix's (tours, the search's gains, LKH's tours and "
            "OR-Tools' arc costs); coordinates are only what the policy and the allocators "
            'see. Rows marked "matrix only (MDS coordinates)" solve the same instances as a '
            "matrix-only request: the matrix over the locations used, coordinates from "
            "classical MDS, the embedding's time included."
        )
    return [f"- {n}" for n in notes] + [""]


def detail_table(
    bench_set: BenchSet, methods: list[Method], cells: dict[tuple[str, str], CellSummary]
) -> list[str]:
    """All four numbers of every cell of one set, plus the paper's value where there is one."""
    published = (
        published_for(bench_set.num_tasks, bench_set.num_robots)
        if (bench_set.group == "protocol")
        else {}
    )
    lines = [f"### {bench_set.describe()}", ""]
    constrained = bench_set.rules_may_leave_tasks
    header = [
        "method",
        "instances",
        "mean makespan" if constrained else "mean max tour",
        "mean total length",
        "mean time",
        "gap to best",
        "p99 (wall − limit)",
    ]
    if constrained:
        header += ["unassigned (answers with any)", "mean max length"]
    header.append("validator")
    bounded = any(
        c.gap_bound is not None for (name, _), c in cells.items() if name == bench_set.name
    )
    if bounded:
        header += ["mean bound", "gap to bound"]
    if bench_set.best_known:
        header.append("gap to best known")
    if published:
        header.append("published max tour (time)")
    lines += _table_head(header)
    shown: set[str] = set()
    for method in methods:
        cell = cells.get((bench_set.name, method.key))
        if cell is None:
            continue
        instances = (
            f"{cell.attempted}"
            if cell.solved == cell.attempted
            else (f"{cell.solved}/{cell.attempted} solved")
        )
        row = [
            cell.label + _subset_mark(cell, bench_set),
            instances,
            _length(cell.mean_makespan if constrained else cell.mean_max_length),
            _length(cell.mean_total_length),
            format_seconds(cell.mean_seconds),
            _gap(cell.gap),
            "—" if cell.p99_overrun_ms is None else f"{cell.p99_overrun_ms:+.0f} ms",
        ]
        if constrained:
            row += [f"{cell.unassigned} ({cell.incomplete})", _length(cell.mean_max_length)]
        row.append(
            f"{cell.checked - cell.failed}/{cell.checked} passed"
            + (" **✗**" if cell.failed else "")
        )
        if bounded:
            row += [_length(cell.mean_bound), _bound_gap(cell)]
        if bench_set.best_known:
            row.append(_gap(cell.gap_best_known))
        if published:
            approach = _published_approach(method)
            value = published.get(approach) if approach else None
            row.append(f"{approach}: {value[0]:.3f} ({value[1]:g} s)" if value else "")
            if value and approach:
                shown.add(approach)
        lines.append("| " + " | ".join(row) + " |")
    for approach, value in published.items():
        if approach not in shown:
            empty = [""] * (len(header) - 2)
            lines.append(
                f"| {approach} (published only) | "
                + " | ".join(empty)
                + f" | {value[0]:.3f} ({value[1]:g} s) |"
            )
    lines.append("")
    return lines


def stage_table(
    sets: list[BenchSet], methods: list[Method], cells: dict[tuple[str, str], CellSummary]
) -> list[str]:
    """Where the fast path's time goes: median inference / routing / total ms per instance."""
    fast = [m for m in methods if m.spec.family != "ortools" and not m.spec.refine]
    if not fast:
        return []
    lines = [
        "## Where the time goes (fast path, median ms per instance: allocation / routing / total)",
        "",
    ]
    header = ["method"] + [s.name for s in sets]
    lines += _table_head(header)
    for method in fast:
        row = [method.label()]
        for s in sets:
            cell = cells.get((s.name, method.key))
            stages = cell.median_stage_ms if cell else {}
            row.append(
                " / ".join(f"{stages[k]:.1f}" for k in ("inference_ms", "routing_ms", "total_ms"))
                if all(k in stages for k in ("inference_ms", "routing_ms", "total_ms"))
                else ""
            )
        lines.append("| " + " | ".join(row) + " |")
    return lines + [""]


def curve_table(curve: dict[str, Any]) -> list[str]:
    if not curve or not curve.get("points"):
        return []
    lines = [f"## Quality versus time on {curve['set']} (first {curve['instances']} instances)", ""]
    lines.append("Each cell: mean max tour length · mean wall time per instance.")
    lines.append("")
    series = list(dict.fromkeys(p["series"] for p in curve["points"]))
    header = ["budget"] + series
    lines += _table_head(header)
    for budget in curve["budgets_ms"]:
        row = [format_limit(budget) if budget else "0 (fast path)"]
        for name in series:
            point = next(
                (p for p in curve["points"] if p["series"] == name and p["budget_ms"] == budget),
                None,
            )
            row.append(
                f"{_length(point['mean_max_length'])} · {format_seconds(point['mean_seconds'])}"
                if point
                else "—"
            )
        lines.append("| " + " | ".join(row) + " |")
    if curve.get("skipped"):
        lines.append("")
        lines += [f"- `{key}` not on the curve: {reason}" for key, reason in curve["skipped"]]
    return lines + [""]


#: The starts the quality-versus-budget table compares: the learned one and the sweep /
#: nearest-depot one it must beat, each as a fast row (budget 0) and refined at fixed budgets.
BUDGET_STARTS = ("gnpn", "baseline")


def _budget_cells(
    bench_set: BenchSet, methods: list[Method], cells: dict[tuple[str, str], CellSummary]
) -> dict[str, dict[int, CellSummary]]:
    by_start: dict[str, dict[int, CellSummary]] = {start: {} for start in BUDGET_STARTS}
    for method in methods:
        spec = method.spec
        if spec.family not in BUDGET_STARTS or spec.samples or spec.mds or spec.served:
            continue
        cell = cells.get((bench_set.name, method.key))
        if cell is None or cell.mean_max_length is None:
            continue
        by_start[spec.family][spec.time_limit_ms(bench_set)] = cell
    return by_start


def budget_table(
    sets: list[BenchSet], methods: list[Method], cells: dict[tuple[str, str], CellSummary]
) -> list[str]:
    """gnPN + refine against sweep / nearest depot + refine at each budget both were run at
    (0 = the fast path), set by set: does the learned start still matter once the search runs?"""
    per_set = {s.name: _budget_cells(s, methods, cells) for s in sets}
    budgets = sorted(
        {b for starts in per_set.values() for b in set(starts["gnpn"]) & set(starts["baseline"])}
    )
    if len(budgets) < 2:
        return []
    lines = [
        "## Quality versus budget: the learned start against the sweep / nearest-depot start",
        "",
        "Each cell: gnPN (+ refine) · sweep / nearest depot + LKH (+ refine) · gnPN's advantage "
        "(1 − gnPN / baseline; positive: the learned start is better), mean max tour on the "
        "same instances, the policy's start only (no companion).",
        "",
    ]
    lines += _table_head(["set"] + [format_limit(b) if b else "0 (fast path)" for b in budgets])
    for name, starts in per_set.items():
        row = [name]
        for budget in budgets:
            learned, baseline = starts["gnpn"].get(budget), starts["baseline"].get(budget)
            if learned is None or baseline is None:
                row.append("—")
                continue
            assert learned.mean_max_length is not None and baseline.mean_max_length is not None
            advantage = 1.0 - learned.mean_max_length / baseline.mean_max_length
            row.append(
                f"{_length(learned.mean_max_length)} · {_length(baseline.mean_max_length)} · "
                f"{advantage * 100:+.1f}%"
            )
        lines.append("| " + " | ".join(row) + " |")
    return lines + [""]


def unassigned_table(
    sets: list[BenchSet], methods: list[Method], cells: dict[tuple[str, str], CellSummary]
) -> list[str]:
    """Tasks left out per row on the sets where a plan serving every task is known to exist
    (target 0)."""
    chosen = [s for s in sets if s.group == "constrained" and s.layout in FEASIBLE_PLAN]
    if not chosen:
        return []
    lines = [
        "## Unassigned tasks where a feasible plan is known (target 0)",
        "",
        "Each cell: tasks left unassigned, summed over the answers · answers that left any "
        "out / answers. Every one of these sets has a plan that serves every task within its "
        "rules: "
        + "; ".join(
            f"{kind}: {FEASIBLE_PLAN[kind]}" for kind in dict.fromkeys(s.layout for s in chosen)
        )
        + ".",
        "",
    ]
    for title, block in _size_blocks("constrained", chosen):
        lines += [f"**{title}**", ""]
        header = ["method"] + [s.name for s in block]
        lines += _table_head(header)
        for method in methods:
            row = [method.label()]
            for s in block:
                cell = cells.get((s.name, method.key))
                if cell is None or cell.solved == 0:
                    row.append("" if cell is None else "no solution")
                    continue
                verdict = "met" if cell.unassigned == 0 else "**missed**"
                row.append(f"{cell.unassigned} · {cell.incomplete}/{cell.solved} · {verdict}")
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    return lines


def validation_summary(cells: list[CellSummary]) -> dict[str, Any]:
    """How many answers the independent validator checked and passed, and which cells failed."""
    checked = sum(c.checked for c in cells)
    failed = sum(c.failed for c in cells)
    return {
        "checked": checked,
        "passed": checked - failed,
        "failed_cells": [
            {"set": c.set, "method": c.method, "failed": c.failed, "checked": c.checked}
            for c in cells
            if c.failed
        ],
    }


def _validation_text(cells: list[CellSummary]) -> str:
    summary = validation_summary(cells)
    text = (
        f"Independent validation (`service/bench/validator.py`: lengths, durations and arrival "
        f"times recomputed in plain Python from the raw data, limits, skills, each task at most "
        f"once, the methods' claimed numbers): **{summary['passed']} of {summary['checked']} "
        f"answers passed**"
    )
    if summary["failed_cells"]:
        text += "; failures (flagged ✗ in the tables) in " + ", ".join(
            f"{c['method']} on {c['set']} ({c['failed']})" for c in summary["failed_cells"]
        )
    return text + "."


def _matrix_partner(bench_set: BenchSet, layout: str | None, sets: list[BenchSet]) -> str | None:
    """The set a comparison measures against: ``None`` = the same set; a layout (``uniform``)
    = the coordinate set whose instances the matrix set holds, if the run has it."""
    if layout is None:
        return bench_set.name
    name = bench_set.name.replace(bench_set.layout, layout, 1)
    return name if any(s.name == name for s in sets) else None


def matrix_comparisons(
    sets: list[BenchSet], methods: list[Method], records: list[InstanceRecord]
) -> list[dict[str, Any]]:
    """``MATRIX_COMPARISONS`` on the instances both rows solved: means, ratio, verdict."""
    keys = {m.key for m in methods}
    solved: dict[tuple[str, str], dict[int, float]] = {}
    for r in records:
        if r.solved and r.max_length is not None:
            solved.setdefault((r.set, r.method), {})[r.instance] = r.max_length
    rows = []
    for what, key_a, layout, key_b, partner, target in MATRIX_COMPARISONS:
        if key_a not in keys or key_b not in keys:
            continue
        for bench_set in sets:
            if bench_set.group != "matrix":
                continue
            if layout is not None and not bench_set.layout.startswith(layout):
                continue
            other = _matrix_partner(bench_set, partner, sets)
            if other is None:
                continue
            a = solved.get((bench_set.name, key_a), {})
            b = solved.get((other, key_b), {})
            common = sorted(set(a) & set(b))
            if not common:
                continue
            mean_a = float(sum(a[i] for i in common) / len(common))
            mean_b = float(sum(b[i] for i in common) / len(common))
            ratio = mean_a / mean_b - 1.0 if mean_b > 0 else 0.0
            rows.append(
                {
                    "what": what,
                    "a": {"set": bench_set.name, "method": key_a},
                    "b": {"set": other, "method": key_b},
                    "instances": len(common),
                    "mean_a": mean_a,
                    "mean_b": mean_b,
                    "ratio_minus_1": ratio,
                    "target": target,
                    "met": None if target is None else bool(ratio <= target + 1e-12),
                }
            )
    return rows


def matrix_comparison_table(comparisons: list[dict[str, Any]]) -> list[str]:
    if not comparisons:
        return []
    lines = [
        "## Matrix sets: comparisons and targets",
        "",
        "Mean max tour of row A and of row B on the instances both solved (the first instances "
        "of each set), and A / B − 1. Targets: refine ≤ OR-Tools 10×T on every matrix set; "
        "the gnPN fast path ≤ nearest depot + LKH on the warehouses; the euclid-matrix "
        "answers within 1 % of the same instances solved from coordinates. Rows without a "
        "target are measurements.",
        "",
        "| comparison | A (set · row) | B (set · row) | instances | A | B | A / B − 1 | target |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in comparisons:
        target = (
            "—"
            if c["target"] is None
            else (f"≤ {c['target'] * 100:+.0f} %: " + ("met" if c["met"] else "**missed**"))
        )
        lines.append(
            f"| {c['what']} | {c['a']['set']} · `{c['a']['method']}` | "
            f"{c['b']['set']} · `{c['b']['method']}` | {c['instances']} | "
            f"{_length(c['mean_a'])} | {_length(c['mean_b'])} | "
            f"{c['ratio_minus_1'] * 100:+.2f} % | {target} |"
        )
    return lines + [""]


def model_sha256(model_path: str | Path | None = None) -> str | None:
    """The weights' sha256 from the checkpoint's card (the shipped model when None)."""
    from ..factory import DEFAULT_MODEL_PATH

    card = Path(model_path or DEFAULT_MODEL_PATH) / "card.json"
    try:
        value = json.loads(card.read_text()).get("weights_sha256")
    except (OSError, ValueError):
        return None
    return str(value) if value else None


def markdown_report(
    *,
    command: str,
    machine: dict[str, Any],
    sets: list[BenchSet],
    methods: list[Method],
    skipped: list[tuple[str, str]],
    cells: list[CellSummary],
    curve: dict[str, Any] | None,
    plots: list[str],
    model_path: str | Path | None = None,
    comparisons: list[dict[str, Any]] | None = None,
    shipment_targets: dict[str, Any] | None = None,
) -> str:
    by_key = {(c.set, c.method): c for c in cells}
    versions = machine["versions"]
    lines = [
        "# gnPN benchmark",
        "",
        f"`{command}`",
        "",
        f"Measured {machine['date_utc']} on {machine['cpu_model']} ({machine['cpu_cores']} cores; "
        f"load average {machine['load_average_1_5_15'][0]} at the start and "
        f"{machine['load_average_end_1_5_15'][0]} at the end, nice {machine['niceness']}), "
        f"Python {machine['python']}, torch {versions.get('torch')}, "
        f"elkai {versions.get('elkai')}, "
        f"OR-Tools {versions.get('ortools')}, commit {(machine['git_commit'] or 'unknown')[:12]}"
        f"{_dirty_text(machine)}, "
        f"model sha256 {model_sha256(model_path) or 'unknown'}.",
        "Every solution was validated (each task exactly once, at most once where limits or "
        "skills may force tasks out; every route from its robot's start to its end) and its "
        "lengths recomputed before scoring. Times are wall-clock per instance, "
        "one instance at a time, after one untimed warm-up solve per method and set.",
        "",
        _validation_text(cells),
        "",
    ]
    if skipped:
        lines += ["Skipped methods:", ""] + [f"- `{k}`: {why}" for k, why in skipped] + [""]
    for group in GROUPS:
        lines += headline_table(group, sets, methods, by_key)
    lines += shipment_target_table(shipment_targets)
    lines += unassigned_table(sets, methods, by_key)
    lines += matrix_comparison_table(comparisons or [])
    lines += curve_table(curve or {})
    lines += budget_table(sets, methods, by_key)
    lines += stage_table([s for s in sets if s.group != "mtsplib"], methods, by_key)
    if plots:
        lines += ["## Plots", ""] + [f"![{Path(p).stem}]({Path(p).name})" for p in plots] + [""]
    lines += ["## Every cell", ""]
    for bench_set in sets:
        lines += detail_table(bench_set, methods, by_key)
    return "\n".join(lines).rstrip() + "\n"


def json_report(
    *,
    command: str,
    machine: dict[str, Any],
    config: dict[str, Any],
    sets: list[BenchSet],
    methods: list[Method],
    skipped: list[tuple[str, str]],
    cells: list[CellSummary],
    records: list[InstanceRecord],
    curve: dict[str, Any] | None,
    comparisons: list[dict[str, Any]] | None = None,
    shipment_targets: dict[str, Any] | None = None,
) -> dict[str, Any]:
    return {
        "schema_version": SCHEMA_VERSION,
        "command": command,
        "machine": machine,
        "model_sha256": model_sha256(config.get("model_path")),
        "config": config,
        "sets": [asdict(s) for s in sets],
        "methods": [{"key": m.key, "label": m.label()} for m in methods],
        "skipped": [{"method": k, "reason": why} for k, why in skipped],
        "cells": [asdict(c) for c in cells],
        "instances": [asdict(r) for r in records],
        "curve": curve,
        "matrix_comparisons": comparisons or [],
        "shipment_targets": shipment_targets,
        "validation": validation_summary(cells),
        "published": {
            "source": SOURCE,
            "values": [
                {
                    "n": s.num_tasks,
                    "m": s.num_robots,
                    "approach": a,
                    "max_length": v[0],
                    "seconds": v[1],
                }
                for s in sets
                if s.group == "protocol"
                for a, v in published_for(s.num_tasks, s.num_robots).items()
            ],
        },
    }


def write_json(path: Path, data: dict[str, Any], *, compact: bool = False) -> None:
    """Strict JSON (no NaN); ``compact`` for the per-instance file of a full run (~15k rows)."""
    if compact:
        text = json.dumps(data, separators=(",", ":"), allow_nan=False)
    else:
        text = json.dumps(data, indent=1, allow_nan=False)
    path.write_text(text + "\n")


def _dirty_text(machine: dict[str, Any]) -> str:
    """`` (uncommitted changes to a, b)`` when the measured source differed from the commit."""
    if not machine.get("git_dirty"):
        return ""
    paths = machine.get("git_dirty_paths") or []
    shown = ", ".join(f"`{p}`" for p in paths[:5]) + (", ..." if len(paths) > 5 else "")
    return f" (uncommitted changes to {shown})" if shown else " (uncommitted changes)"


# -- The shipment sets' targets ----------------------------------------------------------------

#: The fast path's latency target at (100 shipments, 10 robots), on the 95th percentile.
SHIPMENT_LATENCY_TARGET_MS = 200.0
SHIPMENT_LATENCY_SIZE = (100, 10)


def shipment_row_key(methods: list[Method], role: str) -> str | None:
    """The run's row that plays ``role``: the fast path or refine at T (as served where the
    run has that row, else the policy's alone), OR-Tools at T or at 10 T."""
    keys = {m.key for m in methods}
    preferred = {
        "fast": ("gnpn-served", "gnpn"),
        "refine": ("gnpn-served-refine", "gnpn-refine"),
        "ortools": ("ortools",),
        "ortools-10x": ("ortools-10x",),
    }[role]
    return next((key for key in preferred if key in keys), None)


def _paired(
    records: list[InstanceRecord], set_name: str, first: str | None, second: str | None
) -> dict[str, Any] | None:
    """Mean makespan of ``first`` / mean of ``second`` - 1 on the instances where both served
    every shipment and passed the validator (None: a row is missing), and how many instances
    only one of the two answered completely (``first_only``, ``second_only``)."""
    if first is None or second is None:
        return None

    def complete(key: str) -> dict[int, float]:
        return {
            r.instance: r.makespan
            for r in records
            if r.set == set_name
            and r.method == key
            and r.makespan is not None
            and not r.unassigned
            and not r.violations
        }

    a, b = complete(first), complete(second)
    both = sorted(set(a) & set(b))
    alone = {"first_only": len(set(a) - set(b)), "second_only": len(set(b) - set(a))}
    if not both:
        return {"instances": 0, "ratio": None, "met": None, **alone}
    mean_b = float(sum(b[k] for k in both) / len(both))
    ratio = float(sum(a[k] for k in both) / len(both)) / mean_b - 1.0 if mean_b > 0 else 0.0
    return {"instances": len(both), "ratio": ratio, "met": ratio <= 0.0, **alone}


def shipment_targets(
    sets: list[BenchSet], methods: list[Method], records: list[InstanceRecord]
) -> dict[str, Any] | None:
    """The targets of the shipment sets, measured: 0 invalid answers, refine at T <= OR-Tools
    at 10 T and the fast path <= OR-Tools at T on every set (mean makespans on the instances
    both rows answered completely), the fast path at (100, 10) within
    ``SHIPMENT_LATENCY_TARGET_MS`` (95th percentile). None without shipment sets."""
    chosen = [s for s in sets if s.group == "shipments"]
    if not chosen:
        return None
    keys = {
        role: shipment_row_key(methods, role)
        for role in ("fast", "refine", "ortools", "ortools-10x")
    }
    rows = []
    for bench_set in chosen:
        mine = [r for r in records if r.set == bench_set.name]
        rows.append(
            {
                "set": bench_set.name,
                "answers": sum(1 for r in mine if r.solved),
                "invalid": sum(1 for r in mine if r.violations),
                "unassigned": sum(r.unassigned or 0 for r in mine if r.solved),
                "not_solved": sum(1 for r in mine if not r.solved),
                "refine_vs_ortools_10x": _paired(
                    records, bench_set.name, keys["refine"], keys["ortools-10x"]
                ),
                "fast_vs_ortools": _paired(records, bench_set.name, keys["fast"], keys["ortools"]),
            }
        )
    latency_sets = [s.name for s in chosen if (s.num_tasks, s.num_robots) == SHIPMENT_LATENCY_SIZE]
    seconds = sorted(
        r.seconds for r in records if r.method == keys["fast"] and r.set in latency_sets
    )
    latency: dict[str, Any] = {
        "sets": latency_sets,
        "answers": len(seconds),
        "target_ms": SHIPMENT_LATENCY_TARGET_MS,
    }
    if seconds:
        values = [v * 1e3 for v in seconds]
        p95 = float(np.percentile(values, 95))
        latency.update(
            median_ms=float(np.median(values)),
            p95_ms=p95,
            max_ms=float(values[-1]),
            met=p95 <= SHIPMENT_LATENCY_TARGET_MS,
        )
    return {
        "rows": keys,
        "sets": rows,
        "invalid": sum(row["invalid"] for row in rows),
        "fast_path_latency": latency,
    }


def _target_text(result: dict[str, Any] | None) -> str:
    if result is None:
        return "— (row not run)"
    alone = "".join(
        f"; {result[key]} {words} alone served all"
        for key, words in (("first_only", "ours"), ("second_only", "OR-Tools"))
        if result.get(key)
    )
    if result["ratio"] is None:
        return f"— (no instance both answered completely{alone})"
    mark = "✓" if result["met"] else "✗"
    # two decimals: a verdict of a hair above zero must not read "+0.0% ✗"
    return f"{result['ratio'] * 100:+.2f}% {mark} ({result['instances']} inst.{alone})"


def shipment_target_table(targets: dict[str, Any] | None) -> list[str]:
    """One row per shipment set: invalid answers, unassigned shipments, the two quality
    targets; then the fast path's latency at (100, 10)."""
    if not targets:
        return []
    lines = [
        "## Deliveries: the targets",
        "",
        "Quality targets compare mean makespans on the instances both rows answered "
        "completely (every shipment served, the validator passed): ≤ +0.0% meets them.",
        "",
    ]
    lines += _table_head(
        [
            "set",
            "invalid answers (all rows)",
            "unassigned shipments (all rows)",
            "refine (T) vs OR-Tools (10×T)",
            "fast path vs OR-Tools (T)",
        ]
    )
    for row in targets["sets"]:
        invalid = f"{row['invalid']}/{row['answers']}" + (" **✗**" if row["invalid"] else "")
        unsolved = f", {row['not_solved']} without an answer" if row["not_solved"] else ""
        lines.append(
            f"| {row['set']} | {invalid} | {row['unassigned']}{unsolved} | "
            f"{_target_text(row['refine_vs_ortools_10x'])} | "
            f"{_target_text(row['fast_vs_ortools'])} |"
        )
    latency = targets["fast_path_latency"]
    lines.append("")
    if latency.get("answers"):
        mark = "✓" if latency["met"] else "✗"
        lines.append(
            f"Fast path at {SHIPMENT_LATENCY_SIZE[0]} shipments, {SHIPMENT_LATENCY_SIZE[1]} "
            f"robots ({', '.join(latency['sets'])}; {latency['answers']} answers, wall time per "
            f"instance): median {latency['median_ms']:.1f} ms, p95 {latency['p95_ms']:.1f} ms, "
            f"max {latency['max_ms']:.1f} ms; target p95 ≤ {latency['target_ms']:.0f} ms {mark}."
        )
    else:
        lines.append("Fast path latency: no fast-path answer at (100, 10) in this run.")
    return lines + [""]
