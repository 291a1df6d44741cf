"""Tests of the matrix sets (warehouses, Euclidean matrices), the -mds rows, OR-Tools on a
matrix and a small `gnpn bench` run on a matrix set."""

import json

import numpy as np
import pytest

from service.bench.instances import catalogue, select_sets, with_count
from service.bench.matrix_sets import euclidean_matrix, matrix_only
from service.bench.methods import parse_method
from service.cli import main
from service.core import Problem, Solution, TravelCosts, instance_set
from service.core.warehouse import shortest_path_nodes


def _node_matrix(problem: Problem) -> np.ndarray:
    return problem.costs.node_block(np.arange(problem.num_tasks + problem.num_robots))


def test_matrix_group_selects_the_warehouse_and_euclid_matrix_sets():
    """`--sets matrix` picks two-way and one-way warehouses at two sizes and euclid-matrix."""
    names = {s.name for s in select_sets("matrix")}
    assert names == {
        "warehouse-100x5",
        "warehouse-200x10",
        "warehouse-oneway-100x5",
        "warehouse-oneway-200x10",
        "euclid-matrix-100x10",
    }
    seeds = [
        s.seed
        for s in catalogue().values()
        if s.seed is not None and s.group not in ("matrix", "windows")  # windows: their bases'
    ]
    warehouse_seeds = [s.seed for s in select_sets("matrix") if s.layout != "euclid-matrix"]
    assert not set(seeds) & set(warehouse_seeds)  # a family of their own
    assert catalogue()["euclid-matrix-100x10"].seed == catalogue()["uniform-100x10"].seed


@pytest.mark.parametrize("name", ["warehouse-100x5", "warehouse-oneway-100x5"])
def test_matrix_sets_are_reproducible(name):
    """The same seed gives the same matrices, locations and coordinates; instances differ."""
    first = with_count(catalogue()[name], 2).problems()
    again = with_count(catalogue()[name], 2).problems()
    for a, b in zip(first, again, strict=True):
        assert np.array_equal(a.costs.matrix, b.costs.matrix)
        assert np.array_equal(a.costs.locations, b.costs.locations)
        assert np.array_equal(a.tasks, b.tasks) and np.array_equal(a.depots, b.depots)
    assert not np.array_equal(first[0].costs.locations, first[1].costs.locations)
    # instance k does not depend on how many instances are drawn
    assert np.array_equal(
        with_count(catalogue()[name], 1).problems()[0].costs.matrix, first[0].costs.matrix
    )


def test_two_way_warehouse_is_symmetric_and_one_way_is_not():
    """Two-way aisles give symmetric node costs, one-way aisles asymmetric ones."""
    two_way = with_count(catalogue()["warehouse-100x5"], 3).problems()
    one_way = with_count(catalogue()["warehouse-oneway-100x5"], 3).problems()
    for problem in two_way:
        block = _node_matrix(problem)
        assert problem.costs.symmetric and np.array_equal(block, block.T)
    for problem in one_way:
        block = _node_matrix(problem)
        assert not problem.costs.symmetric
        assert np.abs(block - block.T).max() > 1.0  # some trips are much longer one way
    assert two_way[0].num_tasks == 100 and two_way[0].num_robots == 5
    # true coordinates: a task's position is its shelf's, and costs are never shorter than
    # the straight line between shelves
    problem = two_way[0]
    straight = euclidean_matrix(problem.points)
    assert (_node_matrix(problem) >= straight - 1e-9).all()


def test_euclid_matrix_set_is_the_euclidean_matrix_of_the_uniform_instances():
    """euclid-matrix-100x10 holds exactly the distances of uniform-100x10's first instances,
    with MDS coordinates that reproduce them."""
    matrix_set = with_count(catalogue()["euclid-matrix-100x10"], 3).problems()
    uniform = instance_set(100, 10, 3, catalogue()["uniform-100x10"].seed)
    for given, original in zip(matrix_set, uniform, strict=True):
        nodes = np.arange(110)
        expected = np.hypot(*(original.points[:, None, :] - original.points[None, :, :]).T).T
        assert np.array_equal(given.node_distances(nodes[:, None], nodes[None, :]), expected)
        # coordinates are an embedding (not the originals), faithful to the matrix
        assert not np.allclose(given.points, original.points)
        assert np.allclose(euclidean_matrix(given.points), expected, atol=1e-9)


def test_matrix_only_keeps_nodes_and_costs():
    """The -mds version of a problem has the same node costs, so routes score the same."""
    problem = with_count(catalogue()["warehouse-oneway-100x5"], 1).problems()[0]
    embedded = matrix_only(problem)
    assert np.array_equal(_node_matrix(embedded), _node_matrix(problem))
    assert embedded.costs.num_locations <= 105  # only the locations the problem uses
    solution = Solution.from_lists([list(range(k, 100, 5)) for k in range(5)])
    assert np.allclose(solution.lengths(embedded), solution.lengths(problem))


def test_mds_rows_parse_and_label():
    """`gnpn-mds-refine` is the gnPN refine row on the matrix-only version of the problem."""
    spec = parse_method("gnpn-mds-refine")
    assert spec.mds and spec.refine and spec.family == "gnpn"
    assert "matrix only (MDS coordinates)" in spec.label()
    assert not parse_method("nearest-depot-refine").mds


def test_shortest_path_nodes_follow_the_aisles_and_their_directions():
    """Paths are chains of graph edges whose lengths add up to the matrix cost."""
    problem, site = with_count(catalogue()["warehouse-oneway-100x5"], 1).warehouses()[0]
    edges = set(site.edges)
    locations = problem.costs.locations
    for a, b in [
        (locations[100], locations[0]),
        (locations[3], locations[100]),
        (locations[7], locations[42]),
    ]:
        path = shortest_path_nodes(site, int(a), int(b))
        assert path[0] == a and path[-1] == b
        assert all((u, v) in edges for u, v in zip(path[:-1], path[1:], strict=False))
        steps = np.diff(site.coordinates[path], axis=0)
        assert np.hypot(*steps.T).sum() == pytest.approx(site.costs[a, b])


def test_ortools_scores_on_an_asymmetric_matrix():
    """OR-Tools reads the matrix (not the coordinates): on a one-way ring it drives the cheap
    direction, and its lengths come from the matrix."""
    ortools_mtsp = pytest.importorskip("service.bench.ortools_mtsp")
    # locations 0..3 on a ring, 0 the depot: forward 1 per step, backward 10.
    ring = np.full((4, 4), 10.0)
    for a in range(4):
        ring[a, (a + 1) % 4] = 1.0
    costs = TravelCosts(ring, np.array([1, 2, 3, 0]))
    # coordinates put task 2 next to the depot: the Euclidean answer would be another tour
    problem = Problem([[0.0, 0.0]], [[5.0, 0.0], [9.0, 0.0], [0.1, 0.0]], costs)
    integer = ortools_mtsp._integer_distances(problem)
    assert not np.array_equal(integer, integer.T)
    outcome = ortools_mtsp.solve_ortools(problem, time_limit_ms=120_000, solution_limit=50)
    outcome.solution.validate(problem)
    assert outcome.solution.routes == ((0, 1, 2),)
    assert outcome.solution.lengths(problem)[0] == pytest.approx(4.0)
    reverse = Solution.from_lists([[2, 1, 0]])
    assert reverse.lengths(problem)[0] == pytest.approx(40.0)
    euclidean = np.hypot(*np.diff(np.array([[0, 0], [5, 0], [9, 0], [0.1, 0], [0, 0]]), axis=0).T)
    assert euclidean.sum() != pytest.approx(4.0)


def test_bench_run_on_a_matrix_set_writes_the_table(tmp_path):
    """`gnpn bench --sets warehouse-oneway-100x5 --instances 2` writes the matrix table, the
    comparisons, and lengths that the routes reproduce on the matrix."""
    checkpoint = pytest.importorskip("service.policy.checkpoint")
    pytest.importorskip("ortools")
    checkpoint.random_checkpoint(tmp_path / "model")
    status = main(
        ["bench", "--sets", "warehouse-oneway-100x5", "--instances", "2"]
        + ["--refine-instances", "1", "--ortools-instances", "1", "--time-limit-ms", "100"]
        + ["--ortools-solution-limit", "20"]  # OR-Tools answers however loaded the machine
        + ["--methods", "gnpn,gnpn-mds,nearest-depot,gnpn-refine,ortools-10x"]
        + ["--model", str(tmp_path / "model"), "--out", str(tmp_path / "out")]
        + ["--no-plots", "--no-curve", "--no-progress"]
    )
    assert status == 0
    text = (tmp_path / "out" / "bench.md").read_text()
    assert "## Travel-cost matrices" in text
    assert "| gnPN greedy, matrix only (MDS coordinates) |" in text
    assert "## Matrix sets: comparisons and targets" in text
    assert "refine ≤ OR-Tools 10×T" in text and "gnPN fast path ≤ nearest depot" in text
    data = json.loads((tmp_path / "out" / "bench.json").read_text())
    problems = with_count(catalogue()["warehouse-oneway-100x5"], 2).problems()
    counts = {}
    for record in data["instances"]:
        counts[record["method"]] = counts.get(record["method"], 0) + 1
        problem = problems[record["instance"]]
        lengths = Solution.from_lists(record["routes"]).lengths(problem)
        assert record["max_length"] == pytest.approx(float(lengths.max()))
    assert counts == {
        "gnpn": 2,
        "gnpn-mds": 2,
        "nearest-depot": 2,
        "gnpn-refine": 1,
        "ortools-10x": 1,
    }
    assert {c["what"] for c in data["matrix_comparisons"]} >= {"refine ≤ OR-Tools 10×T"}
