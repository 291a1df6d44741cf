"""The seeded shipment families: reproducible request bodies with the contract's field names,
the same stops at every capacity, and a window set whose reference plan keeps every window."""

import numpy as np
import pytest

from service.bench.shipment_sets import (
    SHIPMENT_FAMILIES,
    reference_schedule,
    shipment_problem,
    shipment_request,
    shipment_requests,
)
from service.bench.validator import check_shipments


@pytest.mark.parametrize("family", SHIPMENT_FAMILIES)
def test_instance_k_depends_only_on_the_seed_and_k(family):
    """Instance 1 of a 2-instance set is instance 1 of a 3-instance set of the same seed."""
    two = shipment_requests(family, 6, 2, 3, count=2, seed=7)
    three = shipment_requests(family, 6, 2, 3, count=3, seed=7)
    assert two[1] == three[1]
    assert two[0] != two[1]


@pytest.mark.parametrize("family", SHIPMENT_FAMILIES)
def test_the_capacity_changes_only_the_capacity_and_amount_fields(family):
    """cap1, cap3 and unlimited of one seed: the same stops; unlimited sends neither
    ``capacity`` nor ``amount``."""
    bodies = [shipment_requests(family, 5, 2, c, count=1, seed=3)[0] for c in (1, 3, None)]
    assert [r["capacity"] for r in bodies[0]["robots"]] == [[1], [1]]
    assert [r["capacity"] for r in bodies[1]["robots"]] == [[3], [3]]
    assert all("capacity" not in r for r in bodies[2]["robots"])
    assert all(s["amount"] == [1] for s in bodies[1]["shipments"])
    assert all("amount" not in s for s in bodies[2]["shipments"])
    for body in bodies:
        assert [s["pickup"] for s in body["shipments"]] == [
            s["pickup"] for s in bodies[2]["shipments"]
        ]


def test_clustered_pickups_and_drops_sit_in_two_clusters():
    """The pickups' spread is small next to the distance between the two clusters' means."""
    body = shipment_request("clustered", np.random.default_rng(0), 200, 5, 3)
    pickups = np.array([s["pickup"]["location"] for s in body["shipments"]])
    drops = np.array([s["delivery"]["location"] for s in body["shipments"]])
    apart = float(np.hypot(*(pickups.mean(axis=0) - drops.mean(axis=0))))
    assert apart >= 0.35
    assert float(pickups.std(axis=0).max()) < 0.1 and float(drops.std(axis=0).max()) < 0.1


def test_the_warehouse_set_sends_its_matrix_and_location_indices():
    """Every stop and depot is an index into the square aisle matrix; docks are robots'
    homes, and every shipment has one end at a dock."""
    body = shipment_request("warehouse", np.random.default_rng(1), 20, 5, 3)
    matrix = body["matrices"]["distances"]
    assert all(len(row) == len(matrix) for row in matrix)
    docks = {r["depot_index"] for r in body["robots"]}
    assert len(docks) == 5
    for s in body["shipments"]:
        ends = {s["pickup"]["location_index"], s["delivery"]["location_index"]}
        assert len(ends & docks) >= 1
        assert all(0 <= v < len(matrix) for v in ends)


def test_the_window_families_reference_plan_keeps_every_window_and_capacity_one():
    """The reference schedule (one tote at a time) serves each stop inside its window, and
    the validator passes it with capacity 1."""
    rng = np.random.default_rng(4)
    body = shipment_request("windows", rng, 12, 3, 1)
    depot = np.array(body["robots"][0]["depot"])
    pickups = np.array([s["pickup"]["location"] for s in body["shipments"]])
    drops = np.array([s["delivery"]["location"] for s in body["shipments"]])
    runs, pickup_start, drop_start = reference_schedule(depot, pickups, drops, 3)
    for s, shipment in enumerate(body["shipments"]):
        ((low, high),) = shipment["pickup"]["time_windows"]
        assert low <= pickup_start[s] <= high
        ((low, high),) = shipment["delivery"]["time_windows"]
        assert low <= drop_start[s] <= high
    steps = [
        [{"type": kind, "id": f"s{s}"} for s in run for kind in ("pickup", "delivery")]
        for run in runs
    ]
    assert check_shipments(body, steps).passed
    assert sorted(s for run in runs for s in run) == list(range(12))


@pytest.mark.parametrize("family", SHIPMENT_FAMILIES)
def test_every_family_parses_through_the_api_in_its_node_layout(family):
    """The API's request model accepts every body; shipment s becomes nodes 2s (pickup) and
    2s + 1 (drop) with the body's locations, amount, capacity and windows."""
    body = shipment_request(family, np.random.default_rng(6), 8, 2, 3)
    problem = shipment_problem(body)
    rules = problem.constraints
    assert problem.num_tasks == 16 and list(rules.pair[:4]) == [1, 0, 3, 2]
    assert list(rules.role[:2]) == [1, 2]
    assert rules.capacity.tolist() == [[3.0], [3.0]] and rules.amount[:, 0].tolist() == [1.0] * 16
    for s, shipment in enumerate(body["shipments"]):
        for node, stop in ((2 * s, shipment["pickup"]), (2 * s + 1, shipment["delivery"])):
            if "location" in stop:
                assert problem.tasks[node].tolist() == stop["location"]
            else:
                assert int(problem.costs.locations[node]) == stop["location_index"]
            if "time_windows" in stop:
                assert rules.time_windows[node, 0].tolist() == pytest.approx(
                    stop["time_windows"][0]
                )
