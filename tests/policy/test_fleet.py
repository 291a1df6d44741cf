"""The fleet inputs: zero on the paper's problem, the same on every transformed copy of a
fleet problem, and a skill mask the decoder never breaks."""

import numpy as np
import pytest
import torch

from service.core import Constraints, Problem, instance_set
from service.core.normalize import normalize
from service.policy.checkpoint import load_policy, random_checkpoint
from service.policy.fleet import (
    FLEET_COLUMNS,
    NODE_LAYOUT,
    node_columns,
    skill_mask,
    task_robot_terms,
)
from service.policy.network import PolicyConfig
from service.training.families import FAMILIES, family_problem


def test_the_papers_problem_has_all_fleet_columns_zero():
    """Unit speeds, closed tours, no limit, window, skill or matrix: every column is 0, so
    zero weights on them leave a network as it was."""
    for problem in instance_set(30, 4, 3, 5, "mixed"):
        graph = normalize(problem)
        assert node_columns(problem, graph).shape == (34, FLEET_COLUMNS)
        assert not node_columns(problem, graph).any()
        assert np.abs(task_robot_terms(problem, graph)).max() < 1e-6
    assert len(NODE_LAYOUT) == FLEET_COLUMNS == len(set(NODE_LAYOUT))


@pytest.mark.parametrize("family", FAMILIES)
def test_every_family_fills_its_columns_and_they_survive_shift_scale_and_rotation(family):
    """Each family's columns are finite, and a shifted, scaled, rotated copy of the problem
    (limits, service times, windows and matrices scaled with it) gets the same columns."""
    problem = family_problem(np.random.default_rng(3), family, 40, 4)
    copy = problem.transformed(shift=(5.0, -2.0), scale=3.0, angle=0.7)
    a, b = normalize(problem), normalize(copy)
    columns = node_columns(problem, a)
    assert np.isfinite(columns).all()
    if family not in ("plain", "multi-depot"):  # the paper's problem: all zero
        assert columns.any(), "the family's rule shows in some column"
    np.testing.assert_allclose(columns, node_columns(copy, b), atol=1e-5)
    np.testing.assert_allclose(task_robot_terms(problem, a), task_robot_terms(copy, b), atol=1e-5)


def _skilled_problem(seed: int) -> Problem:
    rng = np.random.default_rng(seed)
    n, m = 60, 5
    problem = instance_set(n, m, 1, seed)[0]
    robot_skills = np.zeros((m, 2), dtype=bool)
    robot_skills[0, 0] = robot_skills[1, 1] = True
    task_skills = np.zeros((n, 2), dtype=bool)
    needs = rng.random(n) < 0.4
    task_skills[needs, rng.integers(0, 2, n)[needs]] = True
    rules = Constraints(m, n, robot_skills=robot_skills, task_skills=task_skills)
    return problem.with_constraints(rules)


@pytest.mark.parametrize(
    "architecture",
    [
        {},
        {"rounds": 2, "start": "baseline", "sector_head": True},
        {"rounds": 1, "start": "decoder"},
    ],
)
def test_an_incompatible_robot_is_never_chosen(tmp_path, architecture):
    """Greedy, arbitrated and sampled allocations (sector cuts included) give every task to a
    robot with all its skills, whatever the random weights prefer."""
    config = PolicyConfig(hidden_dim=16, num_layers=2, **architecture)
    random_checkpoint(tmp_path, config, seed=4)
    policy = load_policy(tmp_path)
    for seed in range(3):
        problem = _skilled_problem(seed)
        allowed = problem.constraints.allowed
        log_probs = policy.log_probs(problem)
        assert torch.isneginf(log_probs[torch.from_numpy(~allowed)]).all()
        proposals = policy.propose(problem, 6, seed)
        assert len(proposals) >= 2
        for allocation in proposals:
            assert allowed[np.arange(problem.num_tasks), allocation].all()


def test_a_task_no_robot_can_serve_stays_unmasked():
    """A task that needs a skill nobody has keeps every robot (the repair drops it and says
    why) instead of a row of -inf."""
    problem = instance_set(6, 2, 1, 0)[0]
    rules = Constraints(
        2,
        6,
        robot_skills=np.array([[True, False], [True, False]]),
        task_skills=np.array([[False, True]] + [[True, False]] * 5),
    )
    mask = skill_mask(problem.with_constraints(rules))
    assert mask[0].all() and mask.all()
