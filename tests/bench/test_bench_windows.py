"""The window sets in `gnpn bench` (each family of window_sets on uniform and warehouse
instances), their scoring on the latest end time, and a small `gnpn bench --sets` run on them
whose every answer passes the independent validator again from the JSON."""

import json

import numpy as np
import pytest

from service.bench.instances import WINDOW_BASES, catalogue, select_sets, with_count
from service.bench.methods import Method, parse_method
from service.bench.runner import run_benchmark
from service.bench.validator import check
from service.bench.window_sets import FAMILIES
from service.cli import main
from service.core import Solution
from service.factory import build_solver


def test_windows_group_has_every_family_on_each_base_with_its_instances():
    """`--sets windows` picks 4 families x (uniform 100x5, uniform 200x10, warehouse 100x5);
    each set carries its plain set's seed (the same instances) and the 1 s refine budget."""
    chosen = select_sets("windows")
    assert {s.name for s in chosen} == {
        f"windows-{family}-{base}" for family in FAMILIES for base in WINDOW_BASES
    }
    known = catalogue()
    for bench_set in chosen:
        base = known[bench_set.base]
        assert (bench_set.seed, bench_set.num_tasks, bench_set.num_robots) == (
            base.seed,
            base.num_tasks,
            base.num_robots,
        )
        assert bench_set.time_limit_ms == 1000 and bench_set.count == 200
        assert bench_set.rules_may_leave_tasks
        assert bench_set.layout in bench_set.describe()
    assert not any(s.rules_may_leave_tasks for s in select_sets("protocol,matrix"))


@pytest.mark.parametrize("name", ["windows-shifts-uniform-100x5", "windows-mixed-warehouse-100x5"])
def test_window_sets_are_their_base_instances_with_windows_independent_of_the_count(name):
    """Instance k is instance k of the plain set with windows (and, for these families,
    shifts) added; it does not depend on the count; its reference plan serves every task and
    keeps every window and shift (validator)."""
    bench_set = catalogue()[name]
    few = with_count(bench_set, 1).windowed()
    more = with_count(bench_set, 2).windowed()
    plain = with_count(catalogue()[bench_set.base], 2).problems()
    for k, instance in enumerate(more):
        problem = instance.problem
        assert np.array_equal(problem.tasks, plain[k].tasks)
        assert np.array_equal(problem.depots, plain[k].depots)
        assert problem.constraints.has_windows and problem.constraints.has_shifts
        verdict = check(problem, instance.reference, require_all=True)
        assert verdict.passed, verdict.violations
    rules_a, rules_b = few[0].problem.constraints, more[0].problem.constraints
    assert np.array_equal(rules_a.time_windows, rules_b.time_windows)
    assert np.array_equal(rules_a.shift, rules_b.shift)
    assert not np.array_equal(more[0].problem.tasks, more[1].problem.tasks)


def test_a_timed_answer_is_scored_on_its_latest_end_and_its_claimed_schedule_checked():
    """The fast path on a shifts set: the record's makespan is the latest end time (the
    solution's, and the validator's from the claimed start times), not the longest duration;
    the claimed schedule passes the validator."""
    bench_set = with_count(catalogue()["windows-shifts-uniform-100x5"], 1)
    row = Method(parse_method("baseline"), build_solver("baseline", refine=False))
    (record,) = run_benchmark([bench_set], [row], progress=False)
    problem = bench_set.problems()[0]
    solution = Solution.from_lists(record.routes)
    assert record.violations == []
    assert record.makespan == pytest.approx(solution.makespan(problem), rel=1e-12)
    ends = [s.end_time for s in solution.schedules(problem)]
    assert record.makespan == pytest.approx(max(ends), rel=1e-12)
    assert record.makespan >= max(record.durations)


def test_bench_run_on_window_sets_writes_the_table(tmp_path):
    """`gnpn bench --sets windows-narrow-uniform-100x5,windows-shifts-warehouse-100x5
    --instances 2` with the fast paths and OR-Tools writes the window table and the validation
    count with no refused answer; every answer in the JSON passes the validator again from its
    routes (re-timed from the raw windows), its makespan is the recomputed latest end. Nothing
    is asserted of how many instances OR-Tools solves within its limit (that depends on the
    machine's speed), only that what it returns is valid."""
    checkpoint = pytest.importorskip("service.policy.checkpoint")
    pytest.importorskip("ortools")
    checkpoint.random_checkpoint(tmp_path / "model")
    names = ("windows-narrow-uniform-100x5", "windows-shifts-warehouse-100x5")
    status = main(
        ["bench", "--sets", ",".join(names), "--instances", "2"]
        + ["--ortools-instances", "1", "--time-limit-ms", "200"]
        + ["--methods", "gnpn,baseline,ortools"]
        + ["--model", str(tmp_path / "model"), "--out", str(tmp_path / "out")]
        + ["--no-plots", "--no-curve", "--no-progress"]
    )
    assert status == 0
    text = (tmp_path / "out" / "bench.md").read_text()
    assert "## Time windows and shifts" in text
    assert "**on uniform-100x5**" in text and "**on warehouse-100x5**" in text
    data = json.loads((tmp_path / "out" / "bench.json").read_text())
    validation = data["validation"]
    assert validation["failed_cells"] == [] and validation["passed"] == validation["checked"]
    fast = [r for r in data["instances"] if r["method"] in ("gnpn", "baseline")]
    assert len(fast) == 8 and all(r["solved"] for r in fast)  # the fast paths always answer
    solved = [r for r in data["instances"] if r["solved"]]
    assert validation["checked"] == len(solved)
    assert f"**{len(solved)} of {len(solved)} answers passed**" in text
    problems = {name: with_count(catalogue()[name], 2).problems() for name in names}
    for record in solved:
        problem = problems[record["set"]][record["instance"]]
        verdict = check(problem, Solution.from_lists(record["routes"]))
        assert verdict.passed, verdict.violations
        assert record["makespan"] == pytest.approx(verdict.measured.makespan, rel=1e-9)
        assert record["unassigned"] == len(verdict.measured.unassigned)
    ortools = {(r["set"], r["instance"]) for r in data["instances"] if r["method"] == "ortools"}
    assert ortools == {(name, 0) for name in names}
