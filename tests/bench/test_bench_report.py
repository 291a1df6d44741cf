"""The quality-versus-budget table: the learned start against the baseline start, per budget."""

from service.bench.instances import select_sets
from service.bench.methods import Method, parse_method
from service.bench.report import budget_table
from service.bench.runner import CellSummary


def _cell(set_name: str, key: str, length: float) -> CellSummary:
    return CellSummary(set_name, key, key, 0, 5, 5, length, None, 0.1, 0.0)


def test_budget_table_compares_both_starts_at_every_shared_budget():
    """Columns are the budgets both starts ran at (0 = fast path); the advantage is
    1 - gnPN / baseline; served, sampled and OR-Tools rows stay out of it."""
    sets = select_sets("uniform-50x5,uniform-100x10")
    keys = [
        "gnpn",
        "gnpn-refine100",
        "gnpn-refine300",
        "baseline",
        "baseline-refine100",
        "baseline-refine300",
        "gnpn-served-refine100",
        "gnpn-best16",
        "ortools100",
    ]
    methods = [Method(parse_method(k)) for k in keys]
    lengths = {
        "gnpn": 2.0,
        "gnpn-refine100": 1.9,
        "gnpn-refine300": 1.8,
        "baseline": 2.5,
        "baseline-refine100": 1.9,
        "baseline-refine300": 1.9,
        "gnpn-served-refine100": 1.0,
        "gnpn-best16": 1.0,
        "ortools100": 1.0,
    }
    cells = {(s.name, k): _cell(s.name, k, v) for s in sets for k, v in lengths.items()}
    del cells[("uniform-100x10", "baseline-refine300")]
    lines = budget_table(sets, methods, cells)
    assert lines[0].startswith("## Quality versus budget")
    header = next(line for line in lines if line.startswith("| set"))
    assert header == "| set | 0 (fast path) | 100 ms | 300 ms |"
    rows = {line.split(" | ")[0][2:]: line for line in lines if line.startswith("| uniform")}
    assert rows["uniform-50x5"] == (
        "| uniform-50x5 | 2.000 · 2.500 · +20.0% | 1.900 · 1.900 · +0.0% | 1.800 · 1.900 · +5.3% |"
    )
    assert rows["uniform-100x10"].endswith("| — |"), "a budget one start lacks on this set"


def test_no_budget_table_without_two_shared_budgets():
    """Only fast rows (one budget): the table is left out."""
    sets = select_sets("uniform-50x5")
    methods = [Method(parse_method(k)) for k in ("gnpn", "baseline")]
    cells = {(sets[0].name, k): _cell(sets[0].name, k, 2.0) for k in ("gnpn", "baseline")}
    assert budget_table(sets, methods, cells) == []


def test_benchmark_results_do_not_make_the_source_dirty():
    """Changes under benchmarks/results (a run's own log) are not source changes; others are."""
    from service.bench.machine import dirty_paths

    porcelain = (
        " M benchmarks/results/search-small.log\n"
        "?? benchmarks/results/search-3s/\n"
        " M service/search/params.py\n"
        "R  docs/old.md -> docs/new.md\n"
        "?? benchmarks/resultsX.txt\n"
    )
    assert dirty_paths(porcelain) == [
        "service/search/params.py",
        "docs/new.md",
        "benchmarks/resultsX.txt",
    ]
    assert dirty_paths(" M benchmarks/results/fast/bench.md\n") == []


def test_the_first_status_line_keeps_its_leading_space(monkeypatch):
    """git's porcelain output reaches ``dirty_paths`` unstripped: a run whose only change is
    its own log (first line " M benchmarks/...") is clean, and a changed source file is named
    whole (the stripped line once lost its first letter)."""
    import subprocess

    from service.bench import machine

    def fake_run(args, **kwargs):
        out = " M benchmarks/results/budget.log\n M service/a.py\n" if "status" in args else "x\n"
        return subprocess.CompletedProcess(args, 0, stdout=out, stderr="")

    monkeypatch.setattr(machine.subprocess, "run", fake_run)
    info = machine.machine_info()
    assert info["git_dirty_paths"] == ["service/a.py"] and info["git_commit"] == "x"


def test_the_report_names_the_uncommitted_paths():
    """A dirty run's header names the changed paths; a clean one says nothing."""
    from service.bench.report import _dirty_text

    assert _dirty_text({"git_dirty": False}) == ""
    assert _dirty_text({"git_dirty": True, "git_dirty_paths": ["a.py", "b.py"]}) == (
        " (uncommitted changes to `a.py`, `b.py`)"
    )
