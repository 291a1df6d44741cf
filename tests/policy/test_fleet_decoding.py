"""Decoding a fleet: service times in the charges, re-cuts to targets, the estimates the
arbiter ranks by, and a decoder that keeps every rule the masks promise."""

import numpy as np
import pytest

from service.core import Constraints, Problem, instance_set
from service.core.normalize import normalize
from service.policy.decoding import (
    LOG_CHARGE_RESOLUTION,
    FleetDecoding,
    decodes_fleet,
    duration_targets,
    fair_targets,
    sector_allocation,
    targeted_cut,
    with_service,
)
from service.policy.robot_matching import FleetEstimates
from service.routing.batched_two_opt import two_opt_lengths


def _circle(n: int, m: int, service=None, speed=None) -> Problem:
    angle = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    tasks = 0.5 + 0.4 * np.column_stack([np.cos(angle), np.sin(angle)])
    rules = Constraints(m, n, service_time=service, speed=speed)
    return Problem(np.full((m, 2), 0.5), tasks, constraints=rules)


def test_fleets_on_coordinates_are_decoded_as_fleets_the_paper_and_matrices_are_not():
    plain = instance_set(20, 3, 1, 0)[0]
    assert not decodes_fleet(plain)
    assert decodes_fleet(_circle(20, 3, service=np.ones(20)))
    assert decodes_fleet(Problem(plain.depots, plain.tasks, open_tour=np.ones(3, dtype=bool)))
    from service.core.embedding import matrix_problem

    points = np.vstack([plain.depots[:1], plain.tasks])
    matrix = np.hypot(*(points[:, None] - points[None]).transpose(2, 0, 1))
    on_matrix = matrix_problem(matrix, np.arange(1, 21), np.zeros(3, np.int64))
    assert not decodes_fleet(on_matrix)


def test_without_service_times_the_charges_stay():
    problem = _circle(40, 4)
    charge = np.random.default_rng(0).normal(0, 0.2, 40)
    assert with_service(problem, normalize(problem), charge, np.zeros(40, dtype=int)) is charge


def test_tasks_that_take_long_to_serve_get_narrower_sectors():
    """Half the circle's tasks take a long service: with them in the charges, the robot with
    the most of them gets fewer tasks than the sweep's equal count, the one with the fewest
    more; a moved copy is cut alike."""
    n, m = 80, 4
    service = np.where(np.arange(n) < n // 2, 1.0, 0.0)
    problem = _circle(n, m, service=service)
    graph = normalize(problem)
    charge = with_service(problem, graph, np.zeros(n), np.zeros(n, dtype=int))
    assert charge[: n // 2].min() > charge[n // 2 :].max()
    cut = sector_allocation(np.zeros(n, dtype=int), charge, graph)
    counts = np.bincount(cut, minlength=m)
    serving = np.bincount(cut[: n // 2], minlength=m)  # long services per robot
    assert counts[serving.argmax()] < n / m < counts[serving.argmin()]
    copy = problem.transformed(shift=(3.0, 1.0), scale=7.0, angle=0.4)
    moved = with_service(copy, normalize(copy), np.zeros(n), np.zeros(n, dtype=int))
    np.testing.assert_allclose(moved, charge, atol=1e-6)


def _charges(values: np.ndarray) -> np.ndarray:
    grid = LOG_CHARGE_RESOLUTION
    return np.exp(np.round(values / grid) * grid)


def test_a_targeted_cut_keeps_fixed_tasks_and_meets_the_targets():
    """Fixed tasks keep their robot; every robot's charge (fixed and cut) ends within one
    task's charge of its target; the owners keep the first cut's angular order."""
    n, m = 120, 4
    problem = _circle(n, m)
    graph = normalize(problem)
    rng = np.random.default_rng(3)
    log_charge = rng.normal(0.0, 0.3, n)
    cut = sector_allocation(np.zeros(n, dtype=int), log_charge, graph)
    relabel = np.array([2, 0, 3, 1])
    kept = relabel[cut]
    fixed = rng.random(n) < 0.15
    kept[fixed] = rng.integers(0, m, fixed.sum())
    charge = _charges(log_charge)
    targets = np.array([0.4, 0.2, 0.25, 0.15]) * charge.sum()
    result = targeted_cut(cut, kept, relabel, log_charge, graph, 0.0, fixed, targets)
    np.testing.assert_array_equal(result[fixed], kept[fixed])
    held = np.bincount(result, charge, m)
    assert np.abs(held - targets).max() <= charge.max() + 1e-9
    fair = fair_targets(cut, log_charge, graph)
    np.testing.assert_allclose(fair, np.full(m, charge.sum() / m))


def test_duration_targets_move_charge_from_slow_robots_and_keep_the_total():
    n, m = 60, 3
    problem = _circle(n, m)
    graph = normalize(problem)
    kept = np.repeat(np.arange(m), n // m)
    log_charge = np.zeros(n)
    targets = duration_targets(kept, log_charge, np.array([2.0, 1.0, 1.0]), graph)
    assert targets.sum() == pytest.approx(float(n))
    assert targets[0] < targets[1] == pytest.approx(targets[2])


def test_the_estimates_are_tours_over_speed_plus_service_and_paths_to_an_end():
    """A closed route: its 2-opt tour over the robot's speed plus its service; a route that
    ends elsewhere: a path to the end, at least the straight line there; an open tour: less
    than its closed tour."""
    rng = np.random.default_rng(5)
    tasks = rng.random((12, 2))
    depots = np.array([[0.5, 0.5]] * 3)
    ends = np.array([[0.5, 0.5], [0.0, 0.0], [0.5, 0.5]])
    rules = Constraints(3, 12, speed=[2.0, 1.0, 1.0], service_time=np.full(12, 0.1))
    problem = Problem(depots, tasks, ends=ends, open_tour=[False, False, True], constraints=rules)
    allocation = np.arange(12) % 3
    durations = FleetEstimates(problem).durations([allocation])[0]
    tours = two_opt_lengths(depots, [tasks[allocation == r] for r in range(3)])
    assert durations[0] == pytest.approx(tours[0] / 2.0 + 0.4)
    assert durations[1] >= np.linalg.norm(depots[1] - ends[1]) + 0.4
    assert durations[2] < tours[2] + 0.4


def test_fleet_decoding_steps_validate_themselves():
    for bad in ({"balancing_rounds": -1}, {"balancing_rounds": True}, {"match_robots": 1}):
        with pytest.raises(ValueError):
            FleetDecoding(**bad)


def test_with_every_step_off_a_fleet_is_decoded_as_before(tmp_path):
    """No service charges, matching, re-cuts or duration judge: the proposals are the ones
    the decoder made before it knew fleets, on ends, speeds, service times and skills."""
    from service.policy.checkpoint import load_policy, random_checkpoint
    from service.policy.network import PolicyConfig
    from service.policy.policy import GnpnPolicy

    config = PolicyConfig(hidden_dim=16, num_layers=2, rounds=2, start="baseline", sector_head=True)
    random_checkpoint(tmp_path, config, seed=3)
    base = load_policy(tmp_path)
    off = FleetDecoding(False, False, False, 0, False)
    rng = np.random.default_rng(2)
    plain = instance_set(60, 4, 1, 7)[0]
    needs = np.zeros((60, 1), dtype=bool)
    needs[rng.random(60) < 0.2] = True
    rules = Constraints(
        4,
        60,
        speed=rng.uniform(0.5, 2.0, 4),
        service_time=rng.uniform(0.0, 0.05, 60),
        robot_skills=np.array([[True], [False], [False], [True]]),
        task_skills=needs,
    )
    problem = Problem(plain.depots, plain.tasks, ends=rng.random((4, 2)), constraints=rules)
    steps_off = GnpnPolicy(base.network, base.card, blind_rival=False, fleet_steps=off)
    before = GnpnPolicy(base.network, base.card, blind_rival=False, fleet_decoding=False)
    for seed in range(2):
        got = steps_off.propose(problem, 3, seed)
        expected = before.propose(problem, 3, seed)
        assert [a.tolist() for a in got] == [a.tolist() for a in expected]


def test_above_the_arbiters_size_the_cut_competes_with_its_recuts(tmp_path):
    """On a large paper's problem the served greedy allocation is the phase-0 cut or one of
    its re-cuts, whichever the estimates rank best: never worse than the cut under them."""
    from service.core.objective import Objective
    from service.policy.checkpoint import load_policy, random_checkpoint
    from service.policy.decoding import ARBITER_MAX_TASKS
    from service.policy.features import canonical_problem
    from service.policy.network import PolicyConfig
    from service.policy.policy import GnpnPolicy

    config = PolicyConfig(hidden_dim=16, num_layers=2, rounds=2, start="baseline", sector_head=True)
    random_checkpoint(tmp_path, config, seed=4)
    base = load_policy(tmp_path)
    problem = instance_set(ARBITER_MAX_TASKS + 60, 6, 1, 3)[0]
    cut_only = GnpnPolicy(base.network, base.card, large_rounds=0).propose(problem, 0, 0)[0]
    served = GnpnPolicy(base.network, base.card).propose(problem, 0, 0)
    assert len(served) == 1 and np.bincount(served[0], minlength=6).sum() == problem.num_tasks
    graph = normalize(problem)
    estimates = FleetEstimates(canonical_problem(graph))
    scores = Objective().batch(estimates.durations([cut_only, served[0]]))
    assert scores[1] <= scores[0] + 1e-12
    assert not np.array_equal(served[0], cut_only), "here a re-cut wins"
    with pytest.raises(ValueError):
        GnpnPolicy(base.network, base.card, large_rounds=-1)
