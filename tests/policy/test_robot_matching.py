"""Handing a shared depot's task sets to the robots that fit them: alike robots keep the cut's
order, ends, speeds and skills decide otherwise, and the matching is the min-max one."""

import itertools

import numpy as np

from service.core import Constraints, Problem, instance_set
from service.policy.robot_matching import FleetEstimates, min_max_matching


def _two_clusters(ends=None, speed=None, skills=None) -> tuple[Problem, np.ndarray]:
    """Robot 0 holds the east cluster, robot 1 the west one (as a sector cut may give them)."""
    rng = np.random.default_rng(0)
    east = rng.normal((5.0, 0.0), 0.3, (10, 2))
    west = rng.normal((-5.0, 0.0), 0.3, (30, 2))
    tasks = np.vstack([east, west])
    rules = Constraints(2, 40, speed=speed, **(skills or {}))
    problem = Problem(np.zeros((2, 2)), tasks, ends=ends, constraints=rules)
    return problem, np.array([0] * 10 + [1] * 30)


def test_alike_robots_keep_the_cuts_sets():
    """On the paper's problem (one depot, robots alike) nothing moves."""
    for problem in instance_set(60, 5, 4, 2):
        allocation = np.random.default_rng(1).integers(0, 5, 60)
        assert np.array_equal(FleetEstimates(problem).matched(allocation), allocation)


def test_a_robot_takes_the_set_near_its_end():
    """Robot 0 ends in the west: it takes the west set, robot 1 (ending east) the east one."""
    problem, allocation = _two_clusters(ends=np.array([[-6.0, 0.0], [6.0, 0.0]]))
    assert FleetEstimates(problem).matched(allocation).tolist() == [1] * 10 + [0] * 30


def test_the_fastest_robot_takes_the_longest_set():
    problem, allocation = _two_clusters(speed=[3.0, 1.0])
    sets = [np.arange(10), np.arange(10, 40)]
    durations = FleetEstimates(problem).set_durations(np.array([0, 1]), sets)
    assert durations[1, 0] < durations[1, 1]  # the west set is quicker for the fast robot
    assert FleetEstimates(problem).matched(allocation).tolist() == [1] * 10 + [0] * 30


def test_a_set_of_skilled_tasks_goes_to_the_robot_with_the_skill():
    """Robot 1 is the faster one, but only robot 0 has the skill the west tasks need."""
    needs = np.zeros((40, 1), dtype=bool)
    needs[10:] = True
    skills = {"robot_skills": np.array([[True], [False]]), "task_skills": needs}
    problem, _ = _two_clusters(speed=[1.0, 3.0], skills=skills)
    allocation = np.array([1] * 10 + [0] * 30)  # already right: it stays
    assert np.array_equal(FleetEstimates(problem).matched(allocation), allocation)


def test_the_matching_is_the_same_on_a_moved_copy():
    rng = np.random.default_rng(4)
    plain = instance_set(50, 4, 1, 3)[0]
    problem = Problem(plain.depots, plain.tasks, ends=rng.random((4, 2)))
    copy = problem.transformed(shift=(12.0, -3.0), scale=40.0, angle=1.1)
    allocation = rng.integers(0, 4, 50)
    assert np.array_equal(
        FleetEstimates(problem).matched(allocation), FleetEstimates(copy).matched(allocation)
    )


def test_min_max_matching_is_the_bottleneck_optimum():
    """Against every permutation: the largest matched cost is the least possible, and among
    those matchings the sum is the least."""
    rng = np.random.default_rng(7)
    for _ in range(30):
        cost = rng.integers(0, 20, (5, 5)).astype(float)
        column = min_max_matching(cost)
        assert sorted(column.tolist()) == list(range(5))
        picked = cost[np.arange(5), column]
        best = min(
            (max(cost[np.arange(5), p]), sum(cost[np.arange(5), p]))
            for p in map(list, itertools.permutations(range(5)))
        )
        assert (picked.max(), picked.sum()) == best
