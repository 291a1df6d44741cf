"""The shipment sets in `gnpn bench`: the catalogue (families, sizes, capacities, seeds shared
across capacities), and the targets table computed from the records (invalid answers, paired
makespan ratios, the fast path's latency), and a small `gnpn bench --sets` run on them whose
every answer passes both validators again from the JSON."""

import json

import pytest

from service.bench.instances import catalogue, select_sets, with_count
from service.bench.methods import SHIPMENT_METHODS, Method, parse_method
from service.bench.report import shipment_row_key, shipment_target_table, shipment_targets
from service.bench.runner import InstanceRecord
from service.bench.shipment_sets import shipment_problem
from service.bench.validator import check, check_shipments, request_steps
from service.cli import main
from service.core import Solution

NAMES = {
    f"pd-{family}-{n}x{m}-{cap}"
    for family in ("uniform", "clustered")
    for n, m in ((50, 5), (100, 10))
    for cap in ("cap1", "cap3", "capinf")
} | {"pd-windows-50x5-cap3", "pd-warehouse-50x5-cap3"}


def test_the_shipments_group_has_every_family_size_and_capacity():
    """`--sets shipments` picks 14 sets at T = 1 s and 20 instances; the three capacities of
    one family and size share their seed (the same stops)."""
    chosen = select_sets("shipments")
    assert {s.name for s in chosen} == NAMES
    by_name = {s.name: s for s in chosen}
    for family in ("uniform", "clustered"):
        seeds = {by_name[f"pd-{family}-50x5-{c}"].seed for c in ("cap1", "cap3", "capinf")}
        assert len(seeds) == 1
    assert len({s.seed for s in chosen}) == 6  # 2 families x 2 sizes + windows + warehouse
    for bench_set in chosen:
        assert bench_set.time_limit_ms == 1000 and bench_set.count == 20
        assert bench_set.rules_may_leave_tasks
        assert "shipments" in bench_set.describe()
    assert by_name["pd-uniform-50x5-capinf"].capacity is None
    assert by_name["pd-clustered-100x10-cap1"].capacity == 1


def test_a_set_bodies_depend_only_on_seed_and_index():
    """Instance 0 of a one-instance set is instance 0 of a two-instance set."""
    bench_set = select_sets("pd-warehouse-50x5-cap3")[0]
    one = with_count(bench_set, 1).shipment_bodies()
    two = with_count(bench_set, 2).shipment_bodies()
    assert one[0] == two[0] and two[0] != two[1]
    assert len(two[1]["shipments"]) == 50 and len(two[1]["robots"]) == 5


def _record(set_name, method, instance, makespan, seconds=0.1, unassigned=0, violations=()):
    return InstanceRecord(
        set=set_name,
        method=method,
        instance=instance,
        solved=makespan is not None,
        seconds=seconds,
        time_limit_ms=0,
        makespan=makespan,
        unassigned=unassigned,
        violations=list(violations),
    )


def test_targets_pair_instances_and_count_invalid_answers():
    """On pd-uniform-100x10-cap3: refine 9 vs OR-Tools 10 T 10 on instance 0 (-10 %, met);
    instance 1 is left out of the pair because refine broke a rule there (counted invalid);
    fast 12 vs OR-Tools T 10 (+20 %, not met); fast-path times 50, 100, 300 ms: p95 280 ms."""
    name = "pd-uniform-100x10-cap3"
    sets = select_sets(name)
    methods = [Method(parse_method(k)) for k in ("gnpn", "gnpn-refine", "ortools", "ortools-10x")]
    records = [
        _record(name, "gnpn-refine", 0, 9.0),
        _record(name, "gnpn-refine", 1, 5.0, violations=["half shipment 's1'"]),
        _record(name, "ortools-10x", 0, 10.0),
        _record(name, "ortools-10x", 1, 10.0),
        _record(name, "gnpn", 0, 12.0, seconds=0.05),
        _record(name, "gnpn", 1, 12.0, seconds=0.1),
        _record(name, "gnpn", 2, 12.0, seconds=0.3, unassigned=1),
        _record(name, "ortools", 0, 10.0),
        _record(name, "ortools", 1, 10.0),
    ]
    targets = shipment_targets(sets, methods, records)
    (row,) = targets["sets"]
    assert row["invalid"] == 1 and targets["invalid"] == 1 and row["unassigned"] == 1
    assert row["refine_vs_ortools_10x"]["instances"] == 1
    assert row["refine_vs_ortools_10x"]["second_only"] == 1
    assert abs(row["refine_vs_ortools_10x"]["ratio"] + 0.1) < 1e-12
    assert row["refine_vs_ortools_10x"]["met"] is True
    assert row["fast_vs_ortools"]["instances"] == 2
    assert abs(row["fast_vs_ortools"]["ratio"] - 0.2) < 1e-12
    assert row["fast_vs_ortools"]["met"] is False
    latency = targets["fast_path_latency"]
    assert latency["answers"] == 3 and abs(latency["p95_ms"] - 280.0) < 1e-9
    assert latency["met"] is False
    text = "\n".join(shipment_target_table(targets))
    assert "-10.00% ✓ (1 inst.; 1 OR-Tools alone served all)" in text
    assert "+20.00% ✗ (2 inst.)" in text
    assert "p95 280.0 ms" in text


def test_the_targets_prefer_the_rows_as_served():
    """With ``--sets shipments`` alone the rows are the service's (policy and sweep), and the
    targets read those."""
    methods = [Method(parse_method(k)) for k in ("gnpn", *SHIPMENT_METHODS)]
    assert shipment_row_key(methods, "fast") == "gnpn-served"
    assert shipment_row_key(methods, "refine") == "gnpn-served-refine"
    assert shipment_row_key(methods, "ortools-10x") == "ortools-10x"


def test_no_shipment_set_no_targets():
    """A run without shipment sets has no targets section."""
    methods = [Method(parse_method("ortools"))]
    assert shipment_targets(select_sets("uniform-50x5"), methods, []) is None
    assert shipment_target_table(None) == []


def test_bench_run_on_shipment_sets_writes_the_targets(tmp_path):
    """`gnpn bench --sets pd-uniform-50x5-cap1,pd-warehouse-50x5-cap3 --instances 1` with the
    served fast path (a random-weight checkpoint) and OR-Tools stopped after 20 solutions: the
    deliveries tables are written, no answer is refused, and every answer in the JSON passes
    both validators again from its routes, on the problem the API parses from the set's body."""
    checkpoint = pytest.importorskip("service.policy.checkpoint")
    pytest.importorskip("ortools")
    checkpoint.random_checkpoint(tmp_path / "model")
    names = ("pd-uniform-50x5-cap1", "pd-warehouse-50x5-cap3")
    status = main(
        ["bench", "--sets", ",".join(names), "--instances", "1"]
        + ["--methods", "gnpn-served,ortools", "--ortools-solution-limit", "20"]
        + ["--model", str(tmp_path / "model"), "--out", str(tmp_path / "out")]
        + ["--no-plots", "--no-curve", "--no-progress", "--no-bounds"]
    )
    assert status == 0
    text = (tmp_path / "out" / "bench.md").read_text()
    assert "## Deliveries: pickup-and-drop shipments" in text
    assert "## Deliveries: the targets" in text
    data = json.loads((tmp_path / "out" / "bench.json").read_text())
    assert data["shipment_targets"]["invalid"] == 0
    records = data["instances"]
    assert {(r["set"], r["method"]) for r in records} == {
        (name, key) for name in names for key in ("gnpn-served", "ortools")
    }
    for record in records:
        assert record["solved"] and record["violations"] == []
        bench_set = with_count(catalogue()[record["set"]], 1)
        body = bench_set.shipment_bodies()[0]
        problem = shipment_problem(body)
        assert problem.constraints.has_pairs and problem.num_tasks == 100
        verdict = check(problem, Solution.from_lists(record["routes"]), require_all=False)
        assert verdict.passed, verdict.violations
        assert record["makespan"] == pytest.approx(verdict.measured.makespan, rel=1e-9)
        steps = request_steps(body, record["routes"])
        shipments = check_shipments(body, steps, require_all=False)
        assert shipments.passed, shipments.violations
        served = sum(1 for route in steps for step in route if step["type"] == "pickup")
        assert record["unassigned"] == 50 - served
