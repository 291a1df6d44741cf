"""Geometry's distances on demand (above the full-matrix size) agree with the matrix's."""

import numpy as np

from service.core import random_problem
from service.search.state import FULL_MATRIX_NODES, Geometry


def test_on_demand_distances_agree_with_hypot_to_the_last_unit():
    """Without a full matrix, sqrt(dx^2 + dy^2) is within one unit in the last place of
    np.hypot (what the matrix holds), for single lookups, broadcast grids and blocks."""
    problem = random_problem(np.random.default_rng(1), FULL_MATRIX_NODES + 10, 3)
    geometry = Geometry(problem)
    assert geometry.matrix is None
    nodes = np.arange(geometry.count)
    grid = geometry.distance(nodes[:200, None], nodes[None, :])
    exact = np.hypot(
        geometry.x[:200, None] - geometry.x[None, :], geometry.y[:200, None] - geometry.y[None, :]
    )
    assert np.all(np.abs(grid - exact) <= np.spacing(exact))
    assert float(geometry.distance(3, 7)) == float(grid[3, 7])
    block = geometry.block(nodes[:50])
    assert np.array_equal(block, grid[:50, :50])
