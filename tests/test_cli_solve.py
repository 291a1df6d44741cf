"""``gnpn solve``: request files and mTSPLib instances in, tours and lengths out."""

import copy
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from service.api.mapping import to_problem
from service.api.schemas import AllocateRequest
from service.bench.validator import check
from service.cli import main
from service.core import Solution, mtsplib_best_known
from tests.api.helpers import (
    assert_valid_delivery_answer,
    assert_valid_fleet_answer,
    has_deliveries,
)

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples").glob("*.json"))


def _solve_json(capsys, *argv):
    assert main(["solve", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _timed(request) -> bool:
    return any("time_windows" in t for t in request["tasks"]) or any(
        "time_window" in r or "committed" in r for r in request["robots"]
    )


def _check_timed(request, response):
    """A windowed answer, rechecked from the raw request by the independent validator (every
    window, shift and claimed time), every task served, committed tasks first."""
    problem = to_problem(AllocateRequest.model_validate(copy.deepcopy(request)))
    index = {t["id"]: k for k, t in enumerate(request["tasks"])}
    routes = response["routes"]
    assert [r["robot_id"] for r in routes] == [r["id"] for r in request["robots"]]
    solution = Solution.from_lists([[index[t] for t in r["task_ids"]] for r in routes])
    verdict = check(
        problem,
        solution,
        lengths=[r["length"] for r in routes],
        durations=[r["duration"] for r in routes],
        arrival_times=[r["arrival_times"] for r in routes],
        start_times=[r["start_time"] for r in routes],
        end_times=[r["end_time"] for r in routes],
        service_starts=[r["service_starts"] for r in routes],
        require_all=True,
    )
    assert verdict.passed, verdict.violations
    for robot, route in zip(request["robots"], routes, strict=True):
        committed = robot.get("committed", [])
        assert route["task_ids"][: len(committed)] == committed
    assert response["summary"]["makespan"] == pytest.approx(max(r["end_time"] for r in routes))
    return [route["length"] for route in routes]


def _check_response(request, response):
    """Every robot has a route in request order, every task is visited once, lengths add up
    (a request with real-fleet fields: checked against the request by the API tests' checker;
    one with windows, shifts or committed work: by the independent validator)."""
    if has_deliveries(request):
        assert_valid_delivery_answer(request, response)
        return [route["length"] for route in response["routes"]]
    if _timed(request):
        return _check_timed(request, response)
    assert_valid_fleet_answer(request, response)
    if any(key in r for r in request["robots"] for key in ("end", "start", "speed", "skills")):
        return [route["length"] for route in response["routes"]]
    robots = {robot["id"]: robot["depot"] for robot in request["robots"]}
    locations = {task["id"]: task["location"] for task in request["tasks"]}
    assert [route["robot_id"] for route in response["routes"]] == list(robots)
    visited = [task for route in response["routes"] for task in route["task_ids"]]
    assert sorted(visited) == sorted(locations)
    lengths = []
    for route in response["routes"]:
        if "matrices" in request:  # lengths along the matrix, in the direction driven
            index = {t["id"]: t["location_index"] for t in request["tasks"]}
            depot_index = {r["id"]: r["depot_index"] for r in request["robots"]}[route["robot_id"]]
            stops = [index[t] for t in route["task_ids"]]
            nodes = [depot_index, *stops, depot_index] if stops else []
            matrix = request["matrices"]["distances"]
            lengths.append(sum(matrix[a][b] for a, b in zip(nodes[:-1], nodes[1:])))
            assert route["length"] == pytest.approx(lengths[-1], rel=1e-12)
            continue
        depot = robots[route["robot_id"]]
        path = np.array([depot, *[locations[t] for t in route["task_ids"]], depot], dtype=float)
        lengths.append(np.hypot(*np.diff(path, axis=0).T).sum())
        assert route["length"] == pytest.approx(lengths[-1], rel=1e-12)
    summary = response["summary"]
    assert summary["makespan"] == pytest.approx(max(lengths))
    assert summary["total_length"] == pytest.approx(sum(lengths))
    assert summary["mean_length"] == pytest.approx(sum(lengths) / len(lengths))
    weight = request.get("objective", {}).get("makespan_weight", 0.9)
    expected = weight * max(lengths) + (1 - weight) * sum(lengths) / len(lengths)
    assert summary["objective"] == pytest.approx(expected)
    return lengths


def test_bundled_examples_exist():
    """A single-depot, a multi-depot, a mixed-fleet, a time-windows (windows, shifts, committed
    work), a deliveries (shipments, capacities, task amounts), a one-way warehouse (matrix) and
    a real warehouse fleet (chargers, speeds, service times, skills, limits) example, each of
    12-30 tasks (a shipment counting as two)."""
    names = [path.name for path in EXAMPLES]
    assert names == [
        "mixed_fleet.json",
        "multi_depot.json",
        "shipments.json",
        "single_depot.json",
        "time_windows.json",
        "warehouse_fleet.json",
        "warehouse_one_way.json",
    ]
    for path in EXAMPLES:
        request = json.loads(path.read_text())
        assert 12 <= len(request["tasks"]) + 2 * len(request.get("shipments", [])) <= 30
        depots = {tuple(robot["depot"]) for robot in request["robots"]}
        kind = path.stem
        if kind == "single_depot":
            assert len(depots) == 1
        elif kind == "time_windows":
            assert len(depots) == 1
            assert sum("time_windows" in t for t in request["tasks"]) >= 5
            assert any(r["time_window"][0] > 0 and r.get("committed") for r in request["robots"])
        elif kind in ("multi_depot", "warehouse_one_way"):
            assert len(depots) == len(request["robots"])
        elif kind == "shipments":
            assert len(request["shipments"]) >= 5 and all(
                "capacity" in r for r in request["robots"]
            )
            assert any("delivery" in t for t in request["tasks"])
        elif kind == "warehouse_fleet":
            assert {tuple(r["end"]) for r in request["robots"] if "end" in r} == {(0, 50), (80, 50)}
            assert len({r["speed"] for r in request["robots"]}) == 4
            assert any(r.get("open_tour") for r in request["robots"])
            assert any("start" in r for r in request["robots"])
        else:
            assert 1 < len(depots) < len(request["robots"])


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_examples_solve_to_valid_responses(capsys, monkeypatch, path):
    """Each example, with the sweep allocator, gives a response of the service's shape; with
    time_limit_ms = 0 no search runs."""
    from service.search import LocalSearchRefiner

    def no_search(*arguments):
        raise AssertionError("time_limit_ms = 0 must not search")

    monkeypatch.setattr(LocalSearchRefiner, "refine", no_search)
    response = _solve_json(capsys, str(path), "--allocator", "sweep")
    _check_response(json.loads(path.read_text()), response)
    assert response["model"]["name"] == "sweep"
    assert set(response["computing_times"]) >= {"inference_ms", "routing_ms", "total_ms"}
    assert response["computing_times"]["search_ms"] >= 0.0


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_text_output_lists_each_robots_tour(capsys, path):
    """Without --json: one line per robot with its tasks in order and its length, then makespan."""
    assert main(["solve", str(path), "--allocator", "baseline"]) == 0
    out = capsys.readouterr().out
    request = json.loads(path.read_text())
    for robot in request["robots"]:
        assert f"  {robot['id']} " in out
    for task in request["tasks"]:
        assert out.count(f" {task['id']} ") == 1
    assert "makespan " in out


def test_warehouse_fleet_text_lists_unassigned_tasks_and_durations(capsys):
    """The fleet example in text: each route's length and duration from its start (or depot)
    to its charger (or last task for the open tour), then the unassigned tasks with their
    codes, then the makespan of the durations."""
    assert (
        main(["solve", str(ROOT / "examples" / "warehouse_fleet.json"), "--allocator", "sweep"])
        == 0
    )
    out = capsys.readouterr().out
    lines = out.splitlines()
    tugger = next(line for line in lines if line.startswith("  tugger"))
    assert tugger.startswith("  tugger      length") and " duration " in tugger
    assert tugger.split("  ")[-1].startswith("depot -> ") and tugger.endswith(" (open tour)")
    picker = next(line for line in lines if line.startswith("  picker-2"))
    assert "start -> " in picker and picker.endswith("-> end")
    assert "unassigned: 3 tasks" in out
    codes = {
        line.split()[0]: line.split()[1]
        for line in lines[lines.index("unassigned: 3 tasks") + 1 :][:3]
    }
    assert codes == {
        "pallet-2": "capacity_exhausted",
        "hazmat-drum": "no_skilled_robot",
        "yard-trailer": "unreachable",
    }
    durations = [
        float(line.split(" duration ")[1].split()[0]) for line in lines if " tasks  " in line
    ]
    assert float(out.split("makespan ")[1].split()[0]) == pytest.approx(max(durations), abs=1e-4)


def test_allow_unassigned_false_exits_2_listing_each_task(monkeypatch, capsys):
    """options.allow_unassigned false and a task that cannot be served: exit 2 (invalid input),
    each left-out task with its code on stderr, nothing on stdout."""
    body = json.loads((ROOT / "examples" / "warehouse_fleet.json").read_text())
    body["options"]["allow_unassigned"] = False
    assert _solve_stdin(monkeypatch, json.dumps(body)) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "infeasible: 3 of 24 tasks cannot be served" in captured.err
    for task_id, code in (("hazmat-drum", "no_skilled_robot"), ("yard-trailer", "unreachable")):
        assert any(line.split()[:2] == [task_id, code] for line in captured.err.splitlines())


def test_mtsplib_eil51_with_five_robots(capsys):
    """eil51, m = 5, sweep: a valid solution whose max tour is above the bound, near best known."""
    response = _solve_json(capsys, "--mtsplib", "eil51", "--robots", "5", "--allocator", "sweep")
    assert len(response["routes"]) == 5
    ids = [task for route in response["routes"] for task in route["task_ids"]]
    visited = sorted(int(task.removeprefix("node-")) for task in ids)
    assert visited == list(range(2, 52))  # TSPLIB nodes 2..51; node 1 is the depot
    known = mtsplib_best_known()["eil51"]
    makespan = response["summary"]["makespan"]
    assert known["lower_bound"] <= makespan <= 1.25 * known["best_known"]["5"]["value"]
    assert makespan == pytest.approx(max(r["length"] for r in response["routes"]))


def test_mtsplib_text_output_prints_the_makespan(capsys):
    """The human-readable output ends with the max-tour length."""
    assert main(["solve", "--mtsplib", "eil51", "--robots", "5", "--allocator", "sweep"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("5 robots, 50 tasks, allocator sweep")
    assert "robot-5" in out and "node-51" in out
    assert float(out.split("makespan ")[1].split()[0]) > 112.07


def test_time_limit_runs_the_search_and_does_not_worsen(capsys):
    """--time-limit > 0 refines the allocation: the objective is no worse than the fast path."""
    example = str(ROOT / "examples" / "mixed_fleet.json")
    fast = _solve_json(capsys, example, "--allocator", "baseline")
    refined = _solve_json(capsys, example, "--allocator", "baseline", "--time-limit", "200")
    _check_response(json.loads(Path(example).read_text()), refined)
    assert refined["summary"]["objective"] <= fast["summary"]["objective"] + 1e-9


def _solve_stdin(monkeypatch, body: str) -> int:
    monkeypatch.setattr(sys, "stdin", io.StringIO(body))
    return main(["solve", "-", "--allocator", "sweep"])


def test_request_from_stdin(monkeypatch, capsys):
    """``gnpn solve -`` reads the request from standard input."""
    body = (ROOT / "examples" / "multi_depot.json").read_text()
    assert _solve_stdin(monkeypatch, body) == 0
    assert "amr-north" in capsys.readouterr().out


def test_invalid_request_names_the_field(monkeypatch, capsys):
    """A request the service would reject is rejected here too (exit 2), with its pointer."""
    duplicate = {
        "robots": [{"id": "r1", "depot": [0, 0]}],
        "tasks": [{"id": "t1", "location": [1, 1]}, {"id": "t1", "location": [2, 2]}],
    }
    assert _solve_stdin(monkeypatch, json.dumps(duplicate)) == 2
    assert "/tasks/1/id: duplicate id" in capsys.readouterr().err
    bad = '{"robots": [{"id": "r1", "depot": [0, "x"]}], "tasks": [], "extra": 1}'
    assert _solve_stdin(monkeypatch, bad) == 2
    err = capsys.readouterr().err
    assert "/robots/0/depot/1" in err and "/extra" in err
    assert _solve_stdin(monkeypatch, "{not json") == 2
    assert "invalid request in stdin" in capsys.readouterr().err


def test_missing_file_is_an_error(capsys):
    """A file that cannot be read: exit 2 and a message, no traceback."""
    missing = ROOT / "examples" / "no-such-request.json"
    assert main(["solve", str(missing), "--allocator", "sweep"]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_missing_model_is_reported(capsys):
    """--allocator gnpn with a checkpoint directory that does not exist: exit 3, the reason."""
    example = str(ROOT / "examples" / "single_depot.json")
    assert main(["solve", example, "--model", str(ROOT / "model_store" / "no-such-model")]) == 3
    assert "model_unavailable" in capsys.readouterr().err


def test_sweep_solve_does_not_load_torch():
    """``gnpn solve --allocator sweep`` never imports torch (a fresh interpreter checks)."""
    code = (
        "import sys; from service.cli import main; "
        "assert main(['solve', '--mtsplib', 'eil51', '--allocator', 'sweep']) == 0; "
        "assert 'torch' not in sys.modules, 'torch was imported'"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr
    assert "makespan" in done.stdout


def test_params_file_is_used_and_a_bad_one_is_refused(tmp_path, capsys):
    """--params: a valid file solves (exit 0); a typo in it exits with the invalid-input code."""
    good = tmp_path / "good.toml"
    good.write_text("[search]\nneighbours = 5\n[lkh]\nmax_trials = 2\n")
    example = ROOT / "examples" / "single_depot.json"
    argv = ["solve", str(example), "--allocator", "sweep", "--time-limit", "50"]
    assert main([*argv, "--params", str(good)]) == 0
    bad = tmp_path / "bad.toml"
    bad.write_text("[search]\nneighbors = 5\n")
    capsys.readouterr()
    assert main([*argv, "--params", str(bad)]) == 2  # EXIT_INVALID_INPUT
    assert "neighbors" in capsys.readouterr().err


def test_plot_draws_the_routes_to_a_png(tmp_path, capsys):
    """--plot OUT.png: the tours print as usual and OUT.png is a real PNG picture (width and
    height from its header, well above a blank image's size)."""
    out = tmp_path / "routes.png"
    example = ROOT / "examples" / "mixed_fleet.json"
    assert main(["solve", str(example), "--allocator", "sweep", "--plot", str(out)]) == 0
    captured = capsys.readouterr()
    assert "makespan " in captured.out and f"routes drawn to {out}" in captured.err
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert width >= 800 and height >= 700
    assert len(data) > 40_000


def test_plot_draws_a_fleet_with_starts_ends_and_left_out_tasks(tmp_path, capsys):
    """--plot on the fleet example: a PNG picture (starts, chargers, an open tour, crosses for
    the unassigned tasks); a matrix-only request is refused before solving (exit 2)."""
    out = tmp_path / "fleet.png"
    example = ROOT / "examples" / "warehouse_fleet.json"
    assert main(["solve", str(example), "--allocator", "sweep", "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 40_000
    capsys.readouterr()
    matrix_only = tmp_path / "matrix.json"
    matrix_only.write_text(
        json.dumps(
            {
                "robots": [{"id": "r", "depot_index": 0}],
                "tasks": [{"id": "t", "location_index": 1}],
                "matrices": {"distances": [[0, 1], [1, 0]]},
            }
        )
    )
    refused = tmp_path / "refused.png"
    assert main(["solve", str(matrix_only), "--allocator", "sweep", "--plot", str(refused)]) == 2
    assert "--plot needs coordinates" in capsys.readouterr().err and not refused.exists()


def test_plot_without_matplotlib_says_what_to_install(tmp_path, capsys, monkeypatch):
    """--plot when matplotlib cannot be imported: exit 2 before solving, a message naming the
    extra to install, no file and no traceback."""
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # makes `import matplotlib` fail
    out = tmp_path / "routes.png"
    example = ROOT / "examples" / "single_depot.json"
    assert main(["solve", str(example), "--allocator", "sweep", "--plot", str(out)]) == 2
    captured = capsys.readouterr()
    assert "--plot needs matplotlib" in captured.err and "[dev]" in captured.err
    assert captured.out == "" and not out.exists()


def test_allow_unassigned_false_counts_a_shipment_as_one_item(monkeypatch, capsys):
    """The infeasible message counts tasks and shipments (a shipment once, not its two stops)."""
    body = json.loads((ROOT / "examples" / "shipments.json").read_text())
    body["options"]["allow_unassigned"] = False
    body["shipments"][0]["amount"] = [5, 6]  # more totes than any robot carries
    assert _solve_stdin(monkeypatch, json.dumps(body)) == 2
    captured = capsys.readouterr()
    # pallet-202 is over every robot's capacity in the example already
    assert "infeasible: 2 of 10 tasks and shipments cannot be served" in captured.err
    for shipment_id in ("order-101", "pallet-202"):
        assert any(
            line.split()[:2] == [shipment_id, "over_capacity"] for line in captured.err.splitlines()
        )
