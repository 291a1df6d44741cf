"""Seeded instance generators (paper section 5.2 and variants): reproducible, and as claimed."""

import numpy as np
import pytest

from service.core import Fleet, InvalidParameterError, TaskLayout, instance_set, random_problem


def _same(a, b):
    return np.array_equal(a.depots, b.depots) and np.array_equal(a.tasks, b.tasks)


def test_sets_are_reproducible_from_their_seed():
    """The same seed gives the same instances; another seed gives others."""
    first = instance_set(20, 3, 4, seed=7)
    again = instance_set(20, 3, 4, seed=7)
    other = instance_set(20, 3, 4, seed=8)
    assert all(_same(a, b) for a, b in zip(first, again, strict=True))
    assert not any(_same(a, b) for a, b in zip(first, other, strict=True))


def test_instance_k_does_not_depend_on_the_set_size():
    """Instance k of a set of 3 is instance k of a set of 10 (each has its own child seed)."""
    small = instance_set(15, 2, 3, seed=11, fleet="mixed")
    large = instance_set(15, 2, 10, seed=11, fleet="mixed")
    assert all(_same(a, b) for a, b in zip(small, large[:3], strict=True))
    assert not _same(large[0], large[1])  # and the instances of a set differ


@pytest.mark.parametrize("fleet", list(Fleet))
@pytest.mark.parametrize("layout", list(TaskLayout))
def test_everything_lies_in_the_unit_square(fleet, layout):
    """Depots and tasks are in [0, 1]^2 (the paper's set-up), clustered tasks clipped into it."""
    for problem in instance_set(60, 5, 10, seed=3, fleet=fleet, layout=layout):
        assert (problem.num_tasks, problem.num_robots) == (60, 5)
        for points in (problem.depots, problem.tasks):
            assert points.min() >= 0.0 and points.max() <= 1.0


def _depot_group_sizes(problem):
    _, counts = np.unique(problem.depots, axis=0, return_counts=True)
    return sorted(counts.tolist(), reverse=True)


@pytest.mark.parametrize("m", [1, 2, 5, 10])
def test_fleets_are_what_they_claim(m):
    """single: one shared depot; multi: all distinct; mixed: more than half share one."""
    for problem in instance_set(10, m, 8, seed=m, fleet=Fleet.SINGLE):
        assert _depot_group_sizes(problem) == [m]
    for problem in instance_set(10, m, 8, seed=m, fleet=Fleet.MULTI):
        assert _depot_group_sizes(problem) == [1] * m
    for problem in instance_set(10, m, 8, seed=m, fleet=Fleet.MIXED):
        sizes = _depot_group_sizes(problem)
        assert sizes[0] > m / 2  # more than half of the robots share a depot
        assert sizes[1:] == [1] * (m - sizes[0])  # the others have their own


def test_mixed_fleet_shuffles_who_shares_the_depot():
    """The robots sharing the depot are not always the first ones."""
    shared_first = [
        bool(np.array_equal(p.depots[0], p.depots[1]))
        for p in instance_set(5, 5, 30, seed=1, fleet=Fleet.MIXED)
    ]
    assert 0 < sum(shared_first) < 30


def test_clustered_tasks_are_more_clustered_than_uniform():
    """Clustered maps have tasks much closer to their nearest neighbour than uniform ones."""

    def mean_nearest(problems):
        values = []
        for problem in problems:
            d = np.hypot(*(problem.tasks[:, None] - problem.tasks[None]).transpose(2, 0, 1))
            np.fill_diagonal(d, np.inf)
            values.append(d.min(axis=1).mean())
        return float(np.mean(values))

    uniform = mean_nearest(instance_set(100, 5, 10, seed=5))
    clustered = mean_nearest(instance_set(100, 5, 10, seed=5, layout="clustered"))
    assert uniform == pytest.approx(0.5 / np.sqrt(100), rel=0.25)  # Poisson: 1 / (2 sqrt(n))
    assert clustered < 0.6 * uniform


def test_zero_tasks_and_string_names_are_accepted():
    """n = 0 is a valid instance; fleets and layouts can be named by their strings."""
    problem = random_problem(np.random.default_rng(0), 0, 3, "multi", "clustered")
    assert (problem.num_tasks, problem.num_robots) == (0, 3)


@pytest.mark.parametrize(("n", "m"), [(-1, 2), (5, 0)])
def test_invalid_sizes_are_rejected(n, m):
    """Negative task counts and fleets without robots are parameter errors."""
    with pytest.raises(InvalidParameterError):
        random_problem(np.random.default_rng(0), n, m)


def test_unknown_fleet_is_rejected():
    """A misspelt fleet is an error, not a silent default."""
    with pytest.raises(ValueError):
        random_problem(np.random.default_rng(0), 5, 2, "multiple")
