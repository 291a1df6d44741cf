"""Non-learned allocators: the equal-count sweep and nearest depot with balancing."""

import math

import numpy as np
import pytest

from service.core import Fleet, Problem, instance_set
from service.heuristics import ALLOCATORS, nearest_depot_allocation, sweep_allocation
from service.heuristics.allocators import default_allocation
from service.routing import LKHSolver, route_assignment


def _counts(assignment, m):
    return np.bincount(assignment, minlength=m)


@pytest.mark.parametrize(("n", "m"), [(0, 3), (1, 3), (2, 5), (10, 3), (50, 5), (101, 10)])
def test_sweep_gives_equal_counts(n, m):
    """Every robot gets floor(n/m) or ceil(n/m) tasks; all tasks are allocated."""
    for problem in instance_set(n, m, 5, seed=n):
        assignment = sweep_allocation(problem)
        assert len(assignment) == n
        counts = _counts(assignment, m)
        assert counts.sum() == n
        assert counts.max() - counts.min() <= 1


def _cyclic_runs(labels):
    """Number of maximal runs of equal labels around a circle."""
    changes = int(np.sum(labels != np.roll(labels, 1)))
    return max(changes, 1)


@pytest.mark.parametrize(("n", "m"), [(30, 3), (50, 5), (200, 10)])
def test_sweep_sectors_are_contiguous_in_angle(n, m):
    """In angular order around the depot each robot holds one contiguous run of tasks."""
    for problem in instance_set(n, m, 5, seed=1):
        assignment = sweep_allocation(problem)
        delta = problem.tasks - problem.depots[0]
        around = assignment[np.argsort(np.arctan2(delta[:, 1], delta[:, 0]))]
        assert _cyclic_runs(around) == m


def test_sweep_starts_after_the_widest_empty_angle():
    """Tasks on the right half of the depot only: the sectors never straddle the empty half."""
    angles = np.linspace(-np.pi / 2 + 0.1, np.pi / 2 - 0.1, 12)
    tasks = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    assignment = sweep_allocation(Problem([[0, 0]] * 3, tasks))
    # Counter-clockwise from the bottom: 4 tasks each, sector 0 first.
    assert assignment.tolist() == [0] * 4 + [1] * 4 + [2] * 4


def test_sweep_around_a_single_depot_hand_example():
    """Four tasks at the compass points, two robots: two adjacent pairs."""
    tasks = [[1, 0], [0, 1], [-1, 0], [0, -1]]
    assignment = sweep_allocation(Problem([[0, 0], [0, 0]], tasks))
    assert _counts(assignment, 2).tolist() == [2, 2]
    # Opposite tasks (east-west, north-south) are never in the same sector.
    assert assignment[0] != assignment[2] and assignment[1] != assignment[3]


def test_nearest_depot_mostly_nearest_and_capped():
    """Multi-depot: most tasks go to their nearest depot, nobody exceeds ceil(1.2 n / m)."""
    shares = []
    for problem in instance_set(100, 5, 10, seed=2, fleet=Fleet.MULTI):
        assignment = nearest_depot_allocation(problem)
        counts = _counts(assignment, 5)
        assert counts.sum() == 100
        assert counts.max() <= math.ceil(1.2 * 100 / 5)
        distances = np.hypot(
            problem.tasks[:, None, 0] - problem.depots[None, :, 0],
            problem.tasks[:, None, 1] - problem.depots[None, :, 1],
        )
        shares.append(np.mean(assignment == distances.argmin(axis=1)))
    assert np.mean(shares) >= 0.8
    assert min(shares) >= 0.6


def test_nearest_depot_without_pressure_is_pure_nearest():
    """When no depot is over its cap, every task goes to its nearest depot."""
    problem = Problem([[0, 0], [10, 0]], [[1, 0], [2, 1], [9, 0], [8, -1]])
    assert nearest_depot_allocation(problem).tolist() == [0, 0, 1, 1]


def test_nearest_depot_cap_gives_way_by_regret():
    """Over the cap, the task that loses least by going elsewhere is the one moved."""
    # Depot 0 is nearest to all three tasks, but may take ceil(1.0 * 3 / 2) = 2 of them.
    problem = Problem([[0, 0], [10, 0]], [[1, 0], [5, 0.1], [0, 1]])
    assignment = nearest_depot_allocation(problem, slack=1.0)
    assert assignment.tolist() == [0, 1, 0]  # the middle task has the smallest regret


def test_mixed_fleet_sweeps_among_robots_sharing_a_depot():
    """Robots that share a depot split its tasks evenly (sweep), the others take their own."""
    for problem in instance_set(60, 5, 5, seed=3, fleet=Fleet.MIXED):
        assignment = nearest_depot_allocation(problem)
        assert _counts(assignment, 5).sum() == 60
        _, group, sizes = np.unique(problem.depots, axis=0, return_inverse=True, return_counts=True)
        shared = np.flatnonzero(sizes[group.reshape(-1)] > 1)
        counts = _counts(assignment, 5)[shared]
        assert counts.max() - counts.min() <= 1


def test_default_allocation_picks_by_fleet():
    """One depot: the sweep; several depots: nearest depot with balancing."""
    single = instance_set(40, 4, 1, seed=4)[0]
    multi = instance_set(40, 4, 1, seed=4, fleet=Fleet.MULTI)[0]
    np.testing.assert_array_equal(default_allocation(single), sweep_allocation(single))
    np.testing.assert_array_equal(default_allocation(multi), nearest_depot_allocation(multi))
    assert set(ALLOCATORS) == {"sweep", "nearest-depot", "baseline"}


def test_allocators_are_deterministic_and_handle_degenerate_maps():
    """Same problem, same allocation; all tasks on the depot still get an even split."""
    problem = Problem([[0.5, 0.5]] * 3, [[0.5, 0.5]] * 7)
    for allocate in ALLOCATORS.values():
        first = allocate(problem)
        np.testing.assert_array_equal(allocate(problem), first)
        assert _counts(first, 3).max() - _counts(first, 3).min() <= 1


def test_sweep_with_lkh_reference_value():
    """Sweep + LKH on uniform (n=50, m=5): mean max tour about 2.25 (docs/benchmarks.md)."""
    problems = instance_set(50, 5, 50, seed=0)
    solver = LKHSolver()
    makespans = [route_assignment(p, sweep_allocation(p), solver).makespan(p) for p in problems]
    assert np.mean(makespans) == pytest.approx(2.25, rel=0.04)


def test_charged_sectors_split_the_charge_evenly_in_angular_order():
    """Twelve tasks on a half circle: equal charges give 4 + 4 + 4; with the last four tasks
    three times as heavy (total 20), each task goes where the middle of its charge falls:
    7 light tasks, then 1 light + 2 heavy, then 2 heavy."""
    from service.heuristics.allocators import charged_sectors

    angles = np.linspace(-np.pi / 2 + 0.1, np.pi / 2 - 0.1, 12)
    tasks = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    even = charged_sectors(np.zeros(2), tasks, 3, np.ones(12))
    assert even.tolist() == [0] * 4 + [1] * 4 + [2] * 4
    heavy = np.array([1.0] * 8 + [3.0] * 4)  # sectors of charge 20/3 each
    assert charged_sectors(np.zeros(2), tasks, 3, heavy).tolist() == [0] * 7 + [1] * 3 + [2] * 2
    with pytest.raises(ValueError, match="positive"):
        charged_sectors(np.zeros(2), tasks, 3, np.zeros(12))


def test_a_phase_moves_every_cut_back_and_wraps_the_last_tasks_into_the_first_sector():
    """Twelve tasks in angular order, three equal-charge sectors: phase 0.5 moves each cut two
    tasks back, so sector 0 holds the first two and the last two tasks; the sizes stay 4; the
    batched phases give the single cuts, phase 0 the plain cut; a phase outside [0, 1) fails."""
    from service.heuristics.allocators import charged_sectors, phased_charged_sectors

    angles = np.linspace(-np.pi / 2 + 0.1, np.pi / 2 - 0.1, 12)
    tasks = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    half = charged_sectors(np.zeros(2), tasks, 3, np.ones(12), phase=0.5)
    assert half.tolist() == [0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 0, 0]
    quarter = charged_sectors(np.zeros(2), tasks, 3, np.ones(12), phase=0.25)
    assert quarter.tolist() == [0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 0]
    heavy = np.array([1.0] * 8 + [3.0] * 4)
    batched = phased_charged_sectors(np.zeros(2), tasks, 3, heavy, [0.0, 0.5, 0.75])
    for row, phase in zip(batched, (0.0, 0.5, 0.75)):
        np.testing.assert_array_equal(row, charged_sectors(np.zeros(2), tasks, 3, heavy, phase))
    assert batched[0].tolist() == [0] * 7 + [1] * 3 + [2] * 2
    with pytest.raises(ValueError, match="phase"):
        charged_sectors(np.zeros(2), tasks, 3, np.ones(12), phase=1.0)


def test_balanced_charges_are_the_cut_of_the_best_round():
    """The balanced sweep's charges (mean 1) cut exactly its best round's sectors, and that
    round's longest tour is at most the equal-count sweep's (its first round)."""
    import time

    from service.heuristics.allocators import charged_sectors
    from service.search.starts import balanced_charges

    problem = instance_set(200, 8, 1, seed=3)[0]
    solution, charge = balanced_charges(problem, LKHSolver(), time.perf_counter() + 60, 8)
    assert charge.shape == (200,) and charge.mean() == pytest.approx(1.0)
    assignment = charged_sectors(problem.depots[0], problem.tasks, 8, charge)
    np.testing.assert_array_equal(assignment, solution.assignment(200))
    sweep = route_assignment(problem, sweep_allocation(problem), LKHSolver())
    assert solution.makespan(problem) <= sweep.makespan(problem) + 1e-9
