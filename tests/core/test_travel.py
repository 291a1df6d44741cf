"""Travel-cost matrices, their MDS embedding and the seeded warehouse maps."""

import numpy as np
import pytest

from service.core import InvalidProblemError, Problem, Solution, TravelCosts
from service.core.embedding import classical_mds
from service.core.warehouse import WarehouseLayout, build_warehouse, warehouse_problem


def _euclidean(points):
    delta = points[:, None, :] - points[None, :, :]
    return np.hypot(delta[..., 0], delta[..., 1])


def test_lengths_come_from_the_matrix_in_the_direction_of_travel():
    """A tour and its reverse are priced differently on an asymmetric matrix."""
    matrix = np.array([[0, 1, 10, 1], [10, 0, 1, 10], [1, 10, 0, 10], [10, 10, 1, 0]], float)
    # tasks at locations 1, 2, 3; the robot's depot at location 0
    costs = TravelCosts(matrix, [1, 2, 3, 0])
    problem = Problem([[0, 0]], [[0, 0], [0, 0], [0, 0]], costs)
    forward = Solution(((0, 1, 2),)).lengths(problem)[0]  # 0->1->2->3->0
    backward = Solution(((2, 1, 0),)).lengths(problem)[0]  # 0->3->2->1->0
    assert forward == 1 + 1 + 10 + 10
    assert backward == matrix[0, 3] + matrix[3, 2] + matrix[2, 1] + matrix[1, 0]
    other = Solution(((0, 2, 1),)).lengths(problem)[0]  # 0->1->3->2->0
    assert other == 1 + 10 + 1 + 1
    assert not costs.symmetric


def test_nodes_at_one_location_share_its_costs_without_copying_the_matrix():
    """Several tasks at one location: node costs are looked up, the matrix is not expanded."""
    rng = np.random.default_rng(0)
    matrix = rng.random((5, 5)) * 10
    np.fill_diagonal(matrix, 0.0)
    costs = TravelCosts(matrix, [3, 3, 1, 0])
    assert costs.matrix.shape == (5, 5)
    assert costs.between(0, 1) == 0.0
    assert costs.between(0, 2) == matrix[3, 1]
    np.testing.assert_array_equal(costs.between(np.array([2, 3]), 0), [matrix[1, 3], matrix[0, 3]])
    assert costs.node_block(np.array([3, 2])).tolist() == [[0.0, matrix[0, 1]], [matrix[1, 0], 0]]


@pytest.mark.parametrize(
    "matrix, locations, match",
    [
        ([[0, 1], [1, 0], [1, 1]], [0, 1], "square"),
        ([[0, -1], [1, 0]], [0, 1], r"matrix\[0\]\[1\]"),
        ([[0, 1], [float("nan"), 0]], [0, 1], r"matrix\[1\]\[0\]"),
        ([[0, 1], [1, 0]], [0, 2], "outside"),
    ],
)
def test_bad_matrices_and_indices_are_refused(matrix, locations, match):
    """Non-square, negative, non-finite matrices and out-of-range locations raise, pointing."""
    with pytest.raises(InvalidProblemError, match=match):
        TravelCosts(matrix, locations)


def test_problem_needs_one_location_per_node():
    """A cost table must locate exactly the problem's tasks and depots."""
    costs = TravelCosts(np.zeros((3, 3)), [0, 1])
    with pytest.raises(InvalidProblemError, match="locate 2 nodes"):
        Problem([[0, 0]], [[1, 1], [2, 2]], costs)


@pytest.mark.parametrize("count", [30, 400])
def test_mds_recovers_a_euclidean_configuration_up_to_rotation(count):
    """Distances between the embedded points equal the matrix (small: full eigh; large: the
    randomised range finder)."""
    rng = np.random.default_rng(count)
    points = rng.random((count, 2)) * [50.0, 20.0]
    embedded = classical_mds(_euclidean(points))
    np.testing.assert_allclose(_euclidean(embedded), _euclidean(points), atol=1e-8)
    # a rigid motion: centred configurations are related by an orthogonal map
    a, b = points - points.mean(0), embedded - embedded.mean(0)
    u, _, vt = np.linalg.svd(b.T @ a)
    np.testing.assert_allclose(b @ (u @ vt), a, atol=1e-8)


def test_warehouse_costs_follow_aisles_not_straight_lines():
    """Neighbouring shelves across an aisle wall cost a walk around, never less than straight."""
    site = build_warehouse(WarehouseLayout(aisles=4, slots=10), np.random.default_rng(1))
    straight = _euclidean(site.coordinates)
    assert (site.costs >= straight - 1e-9).all()
    rows = 12  # slots + 2 cross-aisle rows
    a, b = 3, rows + 3  # row 3 of aisles 0 and 1: 3 apart; the middle cross-aisle is row 5
    assert straight[a, b] == pytest.approx(3.0)
    assert site.costs[a, b] == pytest.approx(2.0 + 3.0 + 2.0)  # to row 5, across, back
    assert np.allclose(site.costs, site.costs.T)


def test_one_way_aisles_make_the_costs_asymmetric_and_stay_connected():
    """One-way aisles: some costs differ from their reverse, all remain finite."""
    rng = np.random.default_rng(7)
    problem, site = warehouse_problem(rng, 60, 4, WarehouseLayout(one_way_share=0.5))
    assert not problem.costs.symmetric
    assert np.isfinite(site.costs).all()
    assert problem.num_tasks == 60 and problem.num_robots == 4
    assert set(problem.costs.locations[:60].tolist()) <= set(site.pick_nodes.tolist())
    assert set(problem.costs.locations[60:].tolist()) <= set(site.dock_nodes.tolist())


def test_policy_on_the_mds_embedding_allocates_like_on_the_coordinates():
    """The shipped policy on a Euclidean matrix's MDS embedding, read as the paper's problem
    (its blind reading: the matrix columns off), gives the same allocation as on the true
    coordinates (graph normalization removes the rotation and reflection); reading the matrix
    too, the served answer is never worse."""
    from service.core.embedding import matrix_problem
    from service.factory import build_solver
    from service.solver import SolveOptions

    solver = build_solver("gnpn", companion=False)
    policy = solver.allocator
    rng = np.random.default_rng(21)
    for _ in range(3):
        points = rng.random((61, 2))
        coordinates = Problem(np.repeat(points[:1], 6, axis=0), points[1:])
        embedded = matrix_problem(_euclidean(points), np.arange(1, 61), np.zeros(6, np.int64))
        proposals = policy.propose(embedded, 0, 0)
        assert np.array_equal(proposals[-1], policy.propose(coordinates, 0, 0)[0])
        a = solver.solve(coordinates, SolveOptions())
        b = solver.solve(embedded, SolveOptions())
        assert b.makespan <= a.makespan * (1 + 1e-9)
