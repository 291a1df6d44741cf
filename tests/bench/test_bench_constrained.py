"""Tests of the constrained sets (speeds, service, range, open, start-end, skills), their
scoring and a small `gnpn bench` run on them."""

import json

import numpy as np
import pytest

from service.bench.constrained_sets import (
    CONSTRAINED_KINDS,
    RANGE_SLACK,
    mean_nearest_neighbour_leg,
    reference_answer,
)
from service.bench.instances import catalogue, select_sets, with_count
from service.bench.methods import Method, Run, parse_method
from service.bench.report import headline_table, unassigned_table
from service.bench.runner import run_benchmark, summarize
from service.bench.validator import check
from service.cli import main
from service.core import Problem, Solution


def _instances(name: str, count: int = 3):
    return with_count(catalogue()[name], count).constrained()


def test_constrained_group_has_every_kind_at_both_sizes_with_own_seeds():
    """`--sets constrained` picks 6 kinds x (100 x 5, 200 x 10); no seed is another set's."""
    chosen = select_sets("constrained")
    assert {s.name for s in chosen} == {
        f"{kind}-{n}x{m}" for kind in CONSTRAINED_KINDS for n, m in ((100, 5), (200, 10))
    }
    others = [s.seed for s in catalogue().values() if s.group != "constrained"]
    assert not {s.seed for s in chosen} & set(others)
    assert len({s.seed for s in chosen}) == 12
    assert catalogue()["range-200x10"].seed == 50 * 1_000_000 + 200 * 100 + 10


@pytest.mark.parametrize("name", [f"{kind}-100x5" for kind in CONSTRAINED_KINDS])
def test_constrained_sets_are_reproducible_and_independent_of_the_count(name):
    """The same seed gives the same instances; instance 1 is the same whatever the count;
    instances differ from each other."""
    few = with_count(catalogue()[name], 2).problems()
    more = with_count(catalogue()[name], 4).problems()
    for a, b in ((few[0], more[0]), (few[1], more[1])):
        assert np.array_equal(a.tasks, b.tasks) and np.array_equal(a.ends, b.ends)
        for field in ("speed", "service_time", "max_distance", "robot_skills", "task_skills"):
            assert np.array_equal(getattr(a.constraints, field), getattr(b.constraints, field))
    assert not np.array_equal(few[0].tasks, few[1].tasks)
    assert few[0].num_tasks == 100 and few[0].num_robots == 5
    assert len(np.unique(few[0].depots, axis=0)) == 1  # single depot


def test_speeds_are_uniform_in_half_to_two():
    """Every robot's speed lies in [0.5, 2] and they differ; nothing else is constrained."""
    speeds = np.concatenate([i.problem.constraints.speed for i in _instances("speeds-200x10")])
    assert speeds.min() >= 0.5 and speeds.max() <= 2.0
    assert speeds.max() - speeds.min() > 0.75
    problem = _instances("speeds-100x5", 1)[0].problem
    assert not problem.constraints.constrained and not problem.constraints.service_time.any()


def test_service_times_are_comparable_to_the_legs():
    """Service times lie in [0, 2 x the mean nearest-neighbour leg] and average about one leg
    (about 0.05 at n = 100)."""
    for instance in _instances("service-100x5"):
        problem = instance.problem
        leg = mean_nearest_neighbour_leg(problem.tasks)
        service = problem.constraints.service_time
        assert 0.03 < leg < 0.08
        assert service.min() >= 0.0 and service.max() <= 2 * leg
        assert 0.7 * leg < service.mean() < 1.3 * leg


def test_mean_nearest_neighbour_leg_by_hand():
    """Points 0, 1 and 3 on a line: nearest legs 1, 1, 2, mean 4 / 3."""
    points = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    assert mean_nearest_neighbour_leg(points) == pytest.approx(4 / 3)


def test_range_limits_are_1_1_times_the_reference_and_the_reference_is_feasible():
    """max_distance = 1.1 x the longest route of the baseline's unconstrained fast path,
    recomputed here; that answer serves every task and passes the validator, so a feasible
    plan exists."""
    for instance in _instances("range-100x5", 2):
        problem = instance.problem
        base = Problem(problem.depots, problem.tasks)
        again = reference_answer(base)
        assert again.routes == instance.reference.routes  # deterministic
        longest = float(again.lengths(base).max())
        np.testing.assert_array_equal(
            problem.constraints.max_distance, np.full(5, RANGE_SLACK * longest)
        )
        verdict = check(problem, instance.reference, require_all=True)
        assert verdict.passed and max(verdict.measured.lengths) == pytest.approx(longest)


def test_open_and_start_end_sets():
    """open: every robot on an open tour; start-end: one shared start, every robot its own
    end, none at the start."""
    for instance in _instances("open-100x5", 2):
        assert instance.problem.open_tour.all()
    for instance in _instances("start-end-200x10", 2):
        problem = instance.problem
        assert not problem.open_tour.any()
        assert len(np.unique(problem.depots, axis=0)) == 1
        assert len(np.unique(problem.ends, axis=0)) == 10
        assert (np.hypot(*(problem.ends - problem.depots).T) > 0).all()


def test_skills_sets_have_a_robot_for_every_skill_and_a_fifth_of_tasks_needing_one():
    """A few robots hold skills, every skill at least one; ~20 % of the tasks need exactly one
    skill, so every task has a robot that may serve it."""
    needing = []
    for instance in _instances("skills-200x10", 4):
        rules = instance.problem.constraints
        assert rules.robot_skills.shape == (10, 2)
        assert rules.robot_skills.any(axis=0).all()
        assert 1 <= rules.robot_skills.any(axis=1).sum() <= 3
        assert rules.task_skills.sum(axis=1).max() == 1
        assert rules.allowed.any(axis=1).all()
        needing.append(rules.task_skills.any(axis=1).mean())
    assert 0.14 < np.mean(needing) < 0.26


class FixedMethod(Method):
    """A fake row answering with a given function of the problem."""

    def __init__(self, key, answer):
        super().__init__(parse_method("sweep"), None)
        self._key, self.answer = key, answer

    @property
    def key(self):
        return self._key

    def run(self, problem, bench_set):
        return Run(self.answer(problem), 0.001, {})


def test_a_broken_answer_on_a_constrained_set_is_flagged_not_fatal():
    """One robot doing every task breaks the range limit: the run goes on, the validator's
    finding is recorded, the cell counts the failure and the table flags it."""
    sets = select_sets("range-100x5", count=2)
    instances = sets[0].constrained()

    def all_on_one(problem):
        return Solution.from_lists([list(range(100))] + [[]] * 4)

    def reference(problem):
        return next(i.reference for i in instances if i.problem is problem)

    def drop_one(problem):
        routes = [list(r) for r in reference(problem).routes]
        routes[0] = routes[0][1:]
        return Solution.from_lists(routes)

    methods = [
        FixedMethod("greedy-one", all_on_one),
        FixedMethod("reference", reference),
        FixedMethod("drops", drop_one),
    ]
    records = run_benchmark(sets, methods, progress=False)
    one = [r for r in records if r.method == "greedy-one"]
    assert all("> max_distance" in r.violations[0] for r in one)
    cells = {c.method: c for c in summarize(sets, methods, records)}
    assert (cells["greedy-one"].failed, cells["greedy-one"].checked) == (2, 2)
    assert cells["greedy-one"].gap is None  # no answer that passed
    assert cells["reference"].failed == 0 and cells["reference"].gap == pytest.approx(0.0)
    assert (cells["drops"].unassigned, cells["drops"].incomplete) == (2, 2)
    assert cells["drops"].failed == 0
    by_key = {(c.set, c.method): c for c in cells.values()}
    table = "\n".join(headline_table("constrained", sets, methods, by_key))
    assert "✗ 2/2 failed validation" in table and "2 unassigned" in table
    missed = "\n".join(unassigned_table(sets, methods, by_key))
    assert "| sweep + LKH | 2 · 2/2 · **missed** |" in missed
    assert "| sweep + LKH | 0 · 0/2 · met |" in missed


def test_bench_run_on_constrained_sets_writes_the_table(tmp_path):
    """`gnpn bench --sets range-100x5,open-100x5 --instances 2` writes the constrained table,
    the unassigned table and the validation count; every answer in the JSON passes the
    validator again from its routes. OR-Tools stops after 20 solutions, not at a time limit,
    so the count is the same on a loaded machine."""
    checkpoint = pytest.importorskip("service.policy.checkpoint")
    pytest.importorskip("ortools")
    checkpoint.random_checkpoint(tmp_path / "model")
    status = main(
        ["bench", "--sets", "range-100x5,open-100x5", "--instances", "2"]
        + ["--ortools-instances", "1", "--ortools-solution-limit", "20"]
        + ["--methods", "gnpn,baseline,ortools"]
        + ["--model", str(tmp_path / "model"), "--out", str(tmp_path / "out")]
        + ["--no-plots", "--no-curve", "--no-progress"]
    )
    assert status == 0
    text = (tmp_path / "out" / "bench.md").read_text()
    assert "## Real fleets" in text
    assert "## Unassigned tasks where a feasible plan is known (target 0)" in text
    assert "**10 of 10 answers passed**" in text
    assert "| OR-Tools (20 solutions) |" in text
    data = json.loads((tmp_path / "out" / "bench.json").read_text())
    assert data["validation"] == {"checked": 10, "passed": 10, "failed_cells": []}
    problems = {
        name: with_count(catalogue()[name], 2).problems() for name in ("range-100x5", "open-100x5")
    }
    for record in data["instances"]:
        problem = problems[record["set"]][record["instance"]]
        verdict = check(problem, Solution.from_lists(record["routes"]))
        assert verdict.passed
        assert record["makespan"] == pytest.approx(verdict.measured.makespan, rel=1e-12)
        assert record["unassigned"] == len(verdict.measured.unassigned)
    assert {(r["method"], r["set"]) for r in data["instances"] if r["method"] == "ortools"} == {
        ("ortools", "range-100x5"),
        ("ortools", "open-100x5"),
    }
