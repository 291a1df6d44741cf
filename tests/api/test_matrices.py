"""POST /allocate with travel-cost matrices: lengths from the matrix, errors with pointers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from service.core.warehouse import WarehouseLayout, warehouse_problem


def _euclidean(points):
    delta = points[:, None, :] - points[None, :, :]
    return np.hypot(delta[..., 0], delta[..., 1])


def _matrix_body(matrix, task_locations, depot_locations, durations=None):
    body = {
        "robots": [{"id": f"r{j}", "depot_index": int(d)} for j, d in enumerate(depot_locations)],
        "tasks": [{"id": f"t{i}", "location_index": int(t)} for i, t in enumerate(task_locations)],
        "matrices": {"distances": np.asarray(matrix).tolist()},
        "options": {"seed": 0},
    }
    if durations is not None:
        body["matrices"]["durations"] = np.asarray(durations).tolist()
    return body


def _route_cost(matrix, depot, stops):
    path = [depot, *stops, depot] if stops else []
    return sum(matrix[a][b] for a, b in zip(path[:-1], path[1:]))


def _check_lengths(body, answer, matrix, key="length"):
    """Every route's length recomputed from the matrix, independently of the service."""
    index_of = {t["id"]: t["location_index"] for t in body["tasks"]}
    for robot, route in zip(body["robots"], answer["routes"], strict=True):
        stops = [index_of[t] for t in route["task_ids"]]
        assert route[key] == pytest.approx(_route_cost(matrix, robot["depot_index"], stops))
    served = sorted(t for r in answer["routes"] for t in r["task_ids"])
    assert served == sorted(index_of)


def test_one_way_warehouse_lengths_come_from_the_matrix(client):
    """An asymmetric aisle matrix: every length is the matrix sum in the direction driven."""
    problem, site = warehouse_problem(
        np.random.default_rng(3), 40, 4, WarehouseLayout(aisles=6, slots=10, one_way_share=0.5)
    )
    n = problem.num_tasks
    locations = problem.costs.locations
    body = _matrix_body(site.costs, locations[:n], locations[n:])
    response = client.post("/allocate", json=body)
    assert response.status_code == 200, response.text
    answer = response.json()
    _check_lengths(body, answer, site.costs)
    assert answer["summary"]["makespan"] == pytest.approx(
        max(r["length"] for r in answer["routes"])
    )
    # the same stops driven the other way round cost something else on one-way aisles
    route = max(answer["routes"], key=lambda r: len(r["task_ids"]))
    index_of = {t["id"]: t["location_index"] for t in body["tasks"]}
    stops = [index_of[t] for t in route["task_ids"]]
    depot = body["robots"][int(route["robot_id"][1:])]["depot_index"]
    assert _route_cost(site.costs, depot, stops[::-1]) != pytest.approx(route["length"])


def test_durations_drive_the_objective_and_distances_the_lengths(client):
    """With both matrices: duration from durations, length from distances, makespan a time."""
    rng = np.random.default_rng(4)
    points = rng.random((12, 2))
    distances = _euclidean(points)
    durations = distances * rng.uniform(1.0, 3.0, size=distances.shape)  # slow lanes
    body = _matrix_body(distances, range(1, 12), [0, 0, 0], durations)
    answer = client.post("/allocate", json=body).json()
    _check_lengths(body, answer, distances, "length")
    _check_lengths(body, answer, durations, "duration")
    assert answer["summary"]["makespan"] == pytest.approx(
        max(r["duration"] for r in answer["routes"])
    )
    assert answer["summary"]["total_duration"] == pytest.approx(
        sum(r["duration"] for r in answer["routes"])
    )


def test_a_euclidean_matrix_answers_at_least_like_the_coordinates(client):
    """Only the distance matrix of a uniform instance (policy on its MDS embedding, the
    baseline allocation competing): the makespan is no more than 2 % above the coordinate
    request's."""
    rng = np.random.default_rng(12)
    points = rng.random((51, 2))
    matrix_body = _matrix_body(_euclidean(points), range(1, 51), [0] * 5)
    coordinate_body = {
        "robots": [{"id": f"r{j}", "depot": points[0].tolist()} for j in range(5)],
        "tasks": [{"id": f"t{i}", "location": points[i + 1].tolist()} for i in range(50)],
    }
    from_matrix = client.post("/allocate", json=matrix_body).json()["summary"]["makespan"]
    from_points = client.post("/allocate", json=coordinate_body).json()["summary"]["makespan"]
    assert from_matrix <= from_points * 1.02


def _errors(response):
    assert response.status_code == 422, response.text
    return {(e["pointer"], e["code"]) for e in response.json()["errors"]}


def test_non_square_and_invalid_entries_point_at_themselves(client):
    """A short row, a negative entry and an overflowing one are 422s naming each entry."""
    body = _matrix_body(np.ones((4, 4)), [1, 2], [0])
    body["matrices"]["distances"][2] = [1.0, 1.0]
    assert ("/matrices/distances/2", "not_square") in _errors(client.post("/allocate", json=body))
    body = _matrix_body(np.ones((4, 4)), [1, 2], [0])
    body["matrices"]["distances"][1][3] = -0.5
    text = json.dumps(body)
    text = text.replace("[1.0, 1.0, 1.0, 1.0]]", "[1.0, 1.0, 1e400, 1.0]]", 1)
    errors = _errors(
        client.post("/allocate", content=text, headers={"content-type": "application/json"})
    )
    assert ("/matrices/distances/1/3", "invalid_cost") in errors
    assert ("/matrices/distances/3/2", "invalid_cost") in errors


def test_indices_out_of_range_and_mixed_entities_are_refused(client):
    """An index outside the matrix, a missing index, and an index without matrices."""
    body = _matrix_body(np.ones((3, 3)), [1, 7], [0])
    assert ("/tasks/1/location_index", "out_of_range") in _errors(
        client.post("/allocate", json=body)
    )
    body = _matrix_body(np.ones((3, 3)), [1, 2], [0])
    del body["robots"][0]["depot_index"]
    body["robots"][0]["depot"] = [0.0, 0.0]
    assert ("/robots/0/depot_index", "missing") in _errors(client.post("/allocate", json=body))
    mixed = {
        "robots": [{"id": "r", "depot": [0, 0]}],
        "tasks": [{"id": "t", "location": [1, 1], "location_index": 0}],
    }
    assert ("/tasks/0/location_index", "index_without_matrices") in _errors(
        client.post("/allocate", json=mixed)
    )
    body = _matrix_body(np.ones((3, 3)), [1], [0], durations=np.ones((2, 2)))
    assert ("/matrices/durations", "size_mismatch") in _errors(client.post("/allocate", json=body))


def test_matrices_above_the_location_cap_get_413(make_client):
    """More locations than GNPN_MAX_LOCATIONS: 413 naming the limit."""
    with make_client(max_locations=5) as client:
        response = client.post("/allocate", json=_matrix_body(np.ones((6, 6)), [1], [0]))
    assert response.status_code == 413
    assert response.json()["code"] == "too_many_locations"
    assert response.json()["limit"] == 5
