"""Symmetric layouts (grids, regular polygons, mirror-symmetric maps) get one canonical frame
whatever the shift, scale, rotation or mirror: the shipped model allocates them identically."""

from __future__ import annotations

import numpy as np
import pytest

from service.core import Problem, normalize
from service.factory import build_solver
from service.routing.lkh import LKHSolver
from service.solver import SolveOptions


def grid(columns: int, rows: int, robots: int) -> Problem:
    xs, ys = np.meshgrid(np.arange(columns, dtype=float), np.arange(rows, dtype=float))
    tasks = np.stack([xs.ravel(), ys.ravel()], axis=1)
    centre = tasks.mean(axis=0)
    return Problem(np.repeat(centre[None], robots, axis=0), tasks)


def polygon(sides: int, robots: int, rings: int = 2) -> Problem:
    angles = 2 * np.pi * np.arange(sides) / sides
    unit = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    tasks = np.concatenate([unit * (r + 1) for r in range(rings)])
    return Problem(np.zeros((robots, 2)), tasks)


def mirror_symmetric(robots: int) -> Problem:
    """Symmetric about the x axis (mean y = 0 in the frame), robots on different depots."""
    rng = np.random.default_rng(5)
    half = rng.random((7, 2)) * [4.0, 2.0] + [0.0, 0.3]
    tasks = np.concatenate([half, half * [1.0, -1.0], [[-1.0, 0.0], [5.0, 0.0]]])
    depots = np.array([[1.0, 0.0], [3.0, 0.0], [2.0, 0.0]])[:robots]
    return Problem(depots, tasks)


def mirrored(problem: Problem) -> Problem:
    flip = np.diag([-1.0, 1.0])
    return Problem(problem.depots @ flip, problem.tasks @ flip)


LAYOUTS = {
    "6x4 grid, 3 robots at its centre": grid(6, 4, 3),
    "5x5 grid, 4 robots": grid(5, 5, 4),
    "square, 2 rings, 2 robots": polygon(4, 2),
    "regular hexagon, 2 rings, 3 robots": polygon(6, 3),
    "regular octagon, 2 rings, 2 robots": polygon(8, 2),
    "mirror-symmetric map, 3 depots": mirror_symmetric(3),
}
# (transform, the factor it scales lengths by)
TRANSFORMS = {
    "x1000 and shifted by 1e5": (lambda p: p.transformed(scale=1e3, shift=(1e5, 1e5)), 1e3),
    "rotated 0.3 rad": (lambda p: p.transformed(angle=0.3), 1.0),
    "rotated 2 rad, x0.01": (
        lambda p: p.transformed(angle=2.0, scale=0.01, shift=(-3.0, 7.0)),
        0.01,
    ),
    "mirrored": (mirrored, 1.0),
    "mirrored and rotated 1 rad": (lambda p: mirrored(p).transformed(angle=1.0), 1.0),
}


@pytest.fixture(scope="module")
def shipped():
    return build_solver("gnpn", tour_solver=LKHSolver(), refine=False)


@pytest.mark.parametrize("layout", LAYOUTS.values(), ids=LAYOUTS.keys())
@pytest.mark.parametrize("transform", TRANSFORMS.values(), ids=TRANSFORMS.keys())
def test_symmetric_layouts_are_allocated_identically(shipped, layout, transform):
    """Identical canonical features (1e-9), allocation and makespan (1e-9 relative) with the
    shipped model for a symmetric layout and its transformed copy."""
    transform, factor = transform
    moved = transform(layout)
    np.testing.assert_allclose(
        normalize(moved).features, normalize(layout).features, rtol=0, atol=1e-9
    )
    original = shipped.solve(layout, SolveOptions())
    copy = shipped.solve(moved, SolveOptions())
    [allocation] = shipped.allocator.propose(layout, 0, 0)
    [moved_allocation] = shipped.allocator.propose(moved, 0, 0)
    np.testing.assert_array_equal(moved_allocation, allocation)
    assert copy.makespan == pytest.approx(original.makespan * factor, rel=1e-9)


def test_a_tie_is_broken_the_same_way_for_every_copy():
    """The 6x4 grid has two equally long diagonals: every transformed copy takes the same one,
    with the same end as origin."""
    layout = grid(6, 4, 3)
    reference = normalize(layout).reference_nodes
    for transform, _ in TRANSFORMS.values():
        assert normalize(transform(layout)).reference_nodes == reference
