"""The sector decoder: shared depots get charged angular sectors, lone depots keep theirs."""

import numpy as np
import pytest
import torch

from service.core import instance_set
from service.core.normalize import normalize
from service.heuristics.allocators import charged_sectors, sweep_allocation
from service.policy.decoding import decode_greedy, sector_allocation, shared_depots
from service.policy.network import PolicyConfig, PolicyNetwork
from service.policy.policy import GnpnPolicy


def test_equal_charges_at_a_single_depot_give_the_sweeps_sector_sizes():
    """One shared depot, all log-charges 0: every robot gets n/m tasks in one angular run."""
    problem = instance_set(60, 4, 1, 5)[0]
    graph = normalize(problem)
    allocation = sector_allocation(np.zeros(60, dtype=np.int64), np.zeros(60), graph)
    assert sorted(np.bincount(allocation, minlength=4).tolist()) == [15, 15, 15, 15]
    expected = charged_sectors(
        graph.canonical_points[60], graph.canonical_points[:60], 4, np.ones(60)
    )
    np.testing.assert_array_equal(allocation, expected)
    assert sorted(np.bincount(sweep_allocation(problem), minlength=4).tolist()) == [15] * 4


def test_a_mixed_fleet_recuts_only_the_shared_depots_tasks():
    """Tasks the allocation gives to lone-depot robots stay; the shared depot's tasks are
    re-cut among its robots whatever robot of it they were given."""
    problem = instance_set(50, 5, 1, 3, fleet="mixed")[0]
    graph = normalize(problem)
    [(_, robots)] = shared_depots(graph)
    lone = np.setdiff1d(np.arange(5), robots)
    rng = np.random.default_rng(0)
    allocation = rng.integers(0, 5, 50)
    log_charge = rng.normal(0, 0.3, 50)
    result = sector_allocation(allocation, log_charge, graph)
    keep = np.isin(allocation, lone)
    np.testing.assert_array_equal(result[keep], allocation[keep])
    assert np.isin(result[~keep], robots).all()
    scrambled = allocation.copy()
    scrambled[~keep] = robots[rng.integers(0, len(robots), (~keep).sum())]
    np.testing.assert_array_equal(sector_allocation(scrambled, log_charge, graph), result)


def test_heavier_charges_far_out_give_far_sectors_fewer_tasks():
    """Charges growing with the distance to the depot: the robot of the farthest tasks gets
    fewer of them than the robot of the nearest."""
    problem = instance_set(400, 6, 1, 8)[0]
    graph = normalize(problem)
    points = graph.canonical_points
    distance = np.hypot(*(points[:400] - points[400]).T)
    allocation = sector_allocation(np.zeros(400, dtype=np.int64), 3.0 * distance, graph)
    counts = np.bincount(allocation, minlength=6)
    mean_distance = np.array([distance[allocation == r].mean() for r in range(6)])
    assert counts[np.argmax(mean_distance)] < counts[np.argmin(mean_distance)]


def test_a_sector_head_network_decodes_and_samples_distinct_cuts():
    """With a sector head (and no arbiter) the greedy proposal is the charged-sector cut of the
    shared depot, and samples (noisy charges) are other cuts, reproducible from the seed."""
    torch.manual_seed(4)
    config = PolicyConfig(hidden_dim=16, num_layers=2, rounds=1, start="baseline", sector_head=True)
    network = PolicyNetwork(config).eval()
    policy = GnpnPolicy(network, {"version": "t"}, arbiter=False)
    problem = instance_set(80, 5, 1, 9)[0]
    graph = normalize(problem)
    from service.policy.features import build_batch

    with torch.inference_mode():
        outputs = network(build_batch([graph], config.neighbours))
    assert outputs.log_charge is not None
    assert abs(float(outputs.log_charge.mean())) < 1e-5, "centred per instance"
    [greedy] = decode_greedy(outputs.log_probs, outputs.log_charge, [graph])
    proposals = policy.propose(problem, samples=6, seed=11)
    np.testing.assert_array_equal(proposals[0], greedy)
    assert 5 <= len(proposals) <= 7, "most noisy cuts differ (repeats are dropped)"
    assert len({p.tobytes() for p in proposals}) == len(proposals)
    again = policy.propose(problem, samples=6, seed=11)
    assert all(np.array_equal(a, b) for a, b in zip(proposals, again))


def test_the_polar_level_describes_each_tasks_angular_bin_around_its_depot():
    """Hand example, one depot at the origin: tasks east at radius 1 and 3, one north at
    radius 2; each task sees its distance, its bin's share, mean and largest distance."""
    from service.policy.features import POLAR_BINS, polar_context

    tasks = np.array([[1.0, 0.0], [3.0, 0.0], [0.0, 2.0]])
    polar = polar_context(tasks, np.zeros((2, 2)))
    np.testing.assert_allclose(polar[:, 0], [1.0, 3.0, 2.0])
    # east bin: 2 tasks, smoothed x 1/2; its neighbours hold none of them
    np.testing.assert_allclose(polar[0, 1:], [0.5 * 2 * POLAR_BINS / 3, 2.0, 3.0], rtol=1e-6)
    np.testing.assert_allclose(polar[2, 1:], [0.5 * 1 * POLAR_BINS / 3, 2.0, 2.0], rtol=1e-6)


def test_the_forward_skips_the_rounds_at_one_depot_without_changing_the_sector_cut():
    """Shipped model, single depot: the network's default forward (rounds skipped: the sectors
    re-cut every task anyway; serving does so above ARBITER_MAX_TASKS, where no arbiter needs
    the rounds' allocation) gives the sector cut decoded after running both rounds."""
    from service.factory import build_allocator
    from service.policy.features import build_batch

    policy = build_allocator("gnpn")
    assert isinstance(policy, GnpnPolicy) and policy.network.config.rounds > 0
    for n, m, seed in ((50, 5, 1), (300, 10, 2)):
        problem = instance_set(n, m, 1, seed)[0]
        graph = normalize(problem)
        batch = build_batch([graph], policy.network.config.neighbours)
        with torch.inference_mode():
            skipped = policy.network(batch)
            full = policy.network(batch, rounds=policy.network.config.rounds)
        assert len(skipped.rounds) == 1 and len(full.rounds) == policy.network.config.rounds
        np.testing.assert_array_equal(
            decode_greedy(skipped.log_probs, skipped.log_charge, [graph])[0],
            decode_greedy(full.log_probs, full.log_charge, [graph])[0],
        )
        assert policy.propose(problem, 4, 3)[0].shape == (n,)


def test_the_arbiter_keeps_the_candidate_with_shorter_judged_tours_and_ties_keep_the_first():
    """Two robots at one depot, tasks in two far clusters: splitting by cluster beats mixing
    them, in either order of the candidates; equal candidates keep the first."""
    from service.core import Problem
    from service.core.objective import Objective
    from service.policy.decoding import arbitrated_allocation, judged_objectives

    tasks = [[5.0, 0.0], [5.0, 1.0], [-5.0, 0.0], [-5.0, 1.0]]
    graph = normalize(Problem([[0.0, 0.0], [0.0, 0.0]], tasks))
    split, mixed = np.array([0, 0, 1, 1]), np.array([0, 1, 0, 1])
    scores = judged_objectives([split, mixed], graph, Objective())
    assert scores[0] < scores[1]
    np.testing.assert_array_equal(arbitrated_allocation([mixed, split], graph, Objective()), split)
    np.testing.assert_array_equal(arbitrated_allocation([split, mixed], graph, Objective()), split)
    np.testing.assert_array_equal(arbitrated_allocation([mixed, mixed], graph, Objective()), mixed)
    swapped = np.array([1, 1, 0, 0])  # the same tours under other robot names: a tie
    np.testing.assert_array_equal(
        arbitrated_allocation([split, swapped], graph, Objective()), split
    )


def test_judged_objectives_rank_like_lkh_on_the_shipped_model():
    """Shipped model, 12 instances (50, 5): the served greedy is the arbiter's choice between
    the sectors and one round's allocation; after LKH it is never worse than the sectors alone
    by more than 2 %, and better on the mean."""
    from service.core.objective import Objective
    from service.factory import build_allocator
    from service.policy.decoding import ARBITER_ROUNDS
    from service.policy.features import build_batch
    from service.routing.lkh import LKHSolver
    from service.routing.protocol import route_assignment

    policy = build_allocator("gnpn")
    assert isinstance(policy, GnpnPolicy)
    solver, served, sectors_only = LKHSolver(), [], []
    for problem in instance_set(50, 5, 12, 61):
        graph = normalize(problem)
        with torch.inference_mode():
            out = policy.network(build_batch([graph], 10), ARBITER_ROUNDS)
        [sectors] = decode_greedy(out.log_probs, out.log_charge, [graph])
        [chosen] = policy.propose(problem, 0, 0)
        [again] = decode_greedy(out.log_probs, out.log_charge, [graph], Objective())
        np.testing.assert_array_equal(chosen, again)
        served.append(route_assignment(problem, chosen, solver).makespan(problem))
        sectors_only.append(route_assignment(problem, sectors, solver).makespan(problem))
    served_, sectors_ = np.array(served), np.array(sectors_only)
    assert (served_ <= sectors_ * 1.02).all()
    assert served_.mean() < sectors_.mean()


def test_the_served_decoder_keeps_the_best_judged_of_the_phased_cuts_and_the_rounds():
    """Shipped model, 12 instances of (50, 10) and (250, 10): the served greedy is the
    candidate with the lowest judged objective among the sector cut at ``arbiter_phases``
    phases (8, then 4 above 200 tasks) and the rounds' argmax, the first on ties; some of the
    chosen cuts are at a phase other than 0."""
    from service.core.objective import Objective
    from service.factory import build_allocator
    from service.policy.decoding import (
        ARBITER_ROUNDS,
        arbiter_phases,
        judged_objectives,
        phased_sector_allocations,
    )
    from service.policy.features import build_batch

    assert (arbiter_phases(200), arbiter_phases(201)) == (8, 4)
    assert (arbiter_phases(250, 2), arbiter_phases(100, 1), arbiter_phases(100, 16)) == (2, 1, 16)
    with pytest.raises(ValueError, match="at least one"):
        arbiter_phases(100, 0)
    policy = build_allocator("gnpn")
    assert isinstance(policy, GnpnPolicy)
    other_phase = 0
    for n in (50, 250):
        for problem in instance_set(n, 10, 6, 83):
            graph = normalize(problem)
            with torch.inference_mode():
                out = policy.network(build_batch([graph], 10), ARBITER_ROUNDS)
            assert out.log_charge is not None
            count = arbiter_phases(n)
            argmax = out.log_probs.argmax(dim=1).numpy()
            cuts = phased_sector_allocations(
                argmax, out.log_charge.numpy(), graph, [k / count for k in range(count)]
            )
            candidates = [*cuts, argmax]
            scores = judged_objectives(candidates, graph, Objective())
            [chosen] = policy.propose(problem, 0, 0)
            best = int(np.argmin(scores))
            np.testing.assert_array_equal(chosen, candidates[best])
            other_phase += int(0 < best < count)
    assert other_phase >= 3


def test_above_the_cap_the_served_decoder_keeps_the_sectors(monkeypatch):
    """An instance with more tasks than ARBITER_MAX_TASKS gets the plain sector cut."""
    import service.policy.decoding as decoding
    from service.core.objective import Objective

    monkeypatch.setattr(decoding, "ARBITER_MAX_TASKS", 10)
    problem = instance_set(40, 4, 1, 2)[0]
    graph = normalize(problem)
    rng = np.random.default_rng(1)
    log_probs = torch.log_softmax(torch.from_numpy(rng.normal(size=(40, 4))).float(), dim=1)
    log_charge = torch.from_numpy(rng.normal(0, 0.3, 40)).float()
    plain = decode_greedy(log_probs, log_charge, [graph])[0]
    judged = decode_greedy(log_probs, log_charge, [graph], Objective())[0]
    np.testing.assert_array_equal(judged, plain)
