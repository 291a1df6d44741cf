"""The gnPN network: probabilities over robots for any fleet, and exact invariance."""

import numpy as np
import pytest
import torch

from service.core import Problem, instance_set, normalize
from service.policy.features import build_batch
from service.policy.network import PolicyConfig, PolicyNetwork, RobotState
from service.policy.policy import GnpnPolicy

CONFIG = PolicyConfig(hidden_dim=32, num_layers=3, neighbours=5)


@pytest.fixture(scope="module")
def policy() -> GnpnPolicy:
    torch.manual_seed(3)
    network = PolicyNetwork(CONFIG)
    # Random weights make near-ties in argmax; sharpen the logits so that argmax is stable.
    with torch.no_grad():
        network.key.weight.mul_(20.0)
    return GnpnPolicy(network, {"version": "test"})


def test_probabilities_sum_to_one_over_each_instances_own_robots():
    """A batch of instances with different fleets gives a distribution over each one's robots."""
    torch.manual_seed(0)
    network = PolicyNetwork(CONFIG).eval()
    problems = [instance_set(7, 3, 1, 1)[0], instance_set(12, 5, 1, 2, fleet="multi")[0]]
    batch = build_batch([normalize(p) for p in problems], CONFIG.neighbours)
    with torch.inference_mode():
        log_probs = network(batch).log_probs
    assert log_probs.shape == (19, 5)
    probs = log_probs.exp()
    np.testing.assert_allclose(probs.sum(1).numpy(), np.ones(19), atol=1e-5)
    assert torch.all(probs[:7, 3:] == 0), "the 3-robot instance must never pick robots 4-5"


def test_batched_forward_equals_one_instance_at_a_time():
    """Packing instances into one graph changes nothing about each instance's output."""
    torch.manual_seed(0)
    network = PolicyNetwork(CONFIG).eval()
    problems = [instance_set(30, 4, 1, s, fleet=f)[0] for s, f in [(1, "single"), (2, "mixed")]]
    graphs = [normalize(p) for p in problems]
    with torch.inference_mode():
        together = network(build_batch(graphs, CONFIG.neighbours)).log_probs
        alone = [network(build_batch([g], CONFIG.neighbours)).log_probs for g in graphs]
    np.testing.assert_allclose(together[:30].numpy(), alone[0].numpy(), atol=1e-5)
    np.testing.assert_allclose(together[30:].numpy(), alone[1].numpy(), atol=1e-5)


@pytest.fixture(scope="module")
def shipped() -> GnpnPolicy:
    from service.factory import build_allocator

    allocator = build_allocator("gnpn")
    assert isinstance(allocator, GnpnPolicy)
    return allocator


@pytest.mark.parametrize("kind", ["random small network", "shipped model"])
@pytest.mark.parametrize("fleet", ["single", "multi", "mixed"])
def test_shifted_scaled_rotated_copy_gets_the_same_allocation(policy, shipped, kind, fleet):
    """Graph normalization makes the allocation independent of the map's frame (paper §4.2),
    for a random network and for the shipped one (its equity rounds and sector head included),
    at a training size and at n = 700."""
    chosen = shipped if kind == "shipped model" else policy
    for seed, n in ((0, 60), (1, 60), (2, 60), (3, 700)):
        problem = instance_set(n, 6, 1, seed, fleet=fleet)[0]
        moved = problem.transformed(shift=(1234.5, -77.0), scale=350.0, angle=2.1)
        original = chosen.propose(problem, 0, 0)[0]
        np.testing.assert_array_equal(chosen.propose(moved, 0, 0)[0], original)


def test_sampling_is_seeded_and_greedy_comes_first(policy):
    """Same seed, same samples; the first proposal is always the greedy argmax."""
    problem = instance_set(40, 5, 1, 9)[0]
    first = policy.propose(problem, 6, seed=11)
    again = policy.propose(problem, 6, seed=11)
    assert len(first) >= 2
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a, b)
    greedy = policy.log_probs(problem).argmax(1).numpy()
    np.testing.assert_array_equal(first[0], greedy)
    assert len({p.tobytes() for p in first}) == len(first), "proposals are distinct"


@pytest.mark.parametrize(
    "depots, tasks",
    [
        ([[0.5, 0.5]], []),  # no task
        ([[0.0, 0.0]] * 3, [[1.0, 1.0]]),  # more robots than tasks
        ([[2.0, 2.0]] * 2, [[2.0, 2.0]] * 5),  # everything at one point
        ([[0.0, 0.0], [1.0, 0.0]], [[0.2, 0.0], [0.9, 0.0], [0.5, 0.0]]),  # collinear
    ],
)
def test_degenerate_problems_get_a_valid_allocation(policy, shipped, depots, tasks):
    """Empty, tiny and coincident inputs give one robot index in range per task, from a random
    network and from the shipped one."""
    problem = Problem(depots, tasks)
    for chosen in (policy, shipped):
        for allocation in chosen.propose(problem, 3, 0):
            assert allocation.shape == (problem.num_tasks,)
            assert ((allocation >= 0) & (allocation < problem.num_robots)).all()


def test_distance_bias_prefers_the_near_depot_when_depots_differ():
    """With the decoder's distance prior alone, each task goes to its nearest depot."""
    torch.manual_seed(0)
    network = PolicyNetwork(CONFIG).eval()
    with torch.no_grad():
        network.query.weight.zero_()  # no learned compatibility: only the distance term
    problem = Problem([[0.0, 0.0], [10.0, 0.0]], [[1.0, 0.5], [9.0, -0.5], [2.0, 1.0]])
    allocation = GnpnPolicy(network, {"version": "t"}).propose(problem, 0, 0)[0]
    np.testing.assert_array_equal(allocation, [0, 1, 0])


def _mixed_batch():
    from service.core import random_problem

    rng = np.random.default_rng(11)
    problems = [random_problem(rng, n, m, f) for n, m, f in ((300, 40, "single"), (97, 5, "mixed"))]
    return problems, [normalize(p) for p in problems]


@pytest.mark.parametrize("network_kind", ["random small network", "shipped model"])
def test_per_instance_scores_equal_the_dense_product(network_kind):
    """The decoder's per-instance products give each task the scores a dense (T, d) x (d, M)
    product over its own instance's robots gives, for a random network and the shipped one."""
    from service.factory import build_allocator
    from service.policy.network import instance_scores

    if network_kind == "shipped model":
        network = build_allocator("gnpn").network
    else:
        torch.manual_seed(0)
        network = PolicyNetwork(PolicyConfig(hidden_dim=16, num_layers=2)).eval()
    _, graphs = _mixed_batch()
    batch = build_batch(graphs, network.config.neighbours)
    with torch.inference_mode():
        h = network.encode(batch)
        queries = network.query(h[batch.task_nodes])
        keys = network.key(h)[batch.robot_nodes]
        scores = instance_scores(queries, keys, batch)
    dense = torch.einsum("td,tmd->tm", queries, keys[batch.task_graph])
    np.testing.assert_allclose(scores.numpy(), dense.numpy(), rtol=1e-4, atol=1e-3)
    assert scores.shape == (397, 40)


def test_sparse_neighbour_mean_and_its_gradient_equal_the_gathered_mean():
    """Eq. 21's mean over k nearest tasks as a sparse product: the forward value (CSR) and the
    gradient (COO) equal gathering each node's neighbours, which pins why training uses COO."""
    _, graphs = _mixed_batch()
    batch = build_batch(graphs, 10)
    torch.manual_seed(1)
    h = torch.randn(batch.features.shape[0], 8, requires_grad=True)
    weights = torch.randn(batch.features.shape[0], 8)
    gathered = (h[batch.neighbours] * batch.neighbour_weight[..., None]).sum(dim=1)
    (gathered * weights).sum().backward()
    expected_grad = h.grad.clone()
    h.grad = None
    sparse = batch.aggregation.matmul(h)
    (sparse * weights).sum().backward()
    np.testing.assert_allclose(sparse.detach().numpy(), gathered.detach().numpy(), atol=1e-6)
    np.testing.assert_allclose(h.grad.numpy(), expected_grad.numpy(), atol=1e-5)
    with torch.no_grad():
        np.testing.assert_allclose(batch.aggregation.matmul(h).numpy(), gathered.numpy(), atol=1e-6)


def test_robot_state_counts_centroids_and_tour_estimates():
    """The equity rounds' robot state of a hand-made allocation: share, centroid, spread,
    closed-form tour estimate and its ratios, an empty robot at its depot."""
    from service.core.normalize import NormalizedGraph

    features = np.array(
        [
            [0, 0.0, 1.0],
            [0, 0.0, 3.0],
            [0, 4.0, 0.0],
            [0, 4.0, 0.0],  # 4 tasks
            [1 / 3, 0.0, 0.0],
            [2 / 3, 0.0, 0.0],
            [1.0, 0.0, 0.0],
        ],  # 3 robots at (0, 0)
        dtype=np.float32,
    )
    graph = NormalizedGraph(features, 4, 3, np.zeros(2), np.eye(2), (0, 1))
    batch = build_batch([graph], 3)
    state = RobotState.of(torch.tensor([0, 0, 1, 1]), batch)
    f = state.features[0].numpy()
    np.testing.assert_allclose(state.centroid[0].numpy(), [[0, 2], [4, 0], [0, 0]], atol=1e-6)
    np.testing.assert_allclose(f[:, 0], [1.5, 1.5, 0.0])  # share: 2 of 4 tasks, 3 robots
    np.testing.assert_allclose(f[:, 6], [1.0, 0.0, 0.0], atol=1e-6)  # spread
    tour = np.array([2 * 2 + 1.786 * 1.0 * np.sqrt(2), 2 * 4, 0.0])
    np.testing.assert_allclose(f[:, 3], tour, rtol=1e-5)
    np.testing.assert_allclose(f[:, 1], tour / tour.mean(), rtol=1e-5)
    np.testing.assert_allclose(f[:, 2], tour / tour.max(), rtol=1e-5)
    np.testing.assert_allclose(f[:, 7], [0, 0, 1])  # the empty robot


def test_equity_rounds_start_from_the_previous_greedy_allocation():
    """Each round is one more (T, M) distribution; zero rounds is the paper's decoder alone,
    and a network runs more rounds than its config names (the round's weights are shared)."""
    torch.manual_seed(2)
    network = PolicyNetwork(PolicyConfig(hidden_dim=16, num_layers=2, rounds=2)).eval()
    problems, graphs = _mixed_batch()
    batch = build_batch(graphs, 10)
    with torch.inference_mode():
        rounds = network.forward_rounds(batch)
        paper = network.forward_rounds(batch, rounds=0)
        longer = network.forward_rounds(batch, rounds=4)
        outputs = network(batch)
    assert len(rounds) == 3 and len(paper) == 1 and len(longer) == 5
    assert torch.equal(paper[0], rounds[0]) and torch.equal(longer[2], rounds[2])
    assert len(outputs.rounds) == 3 and torch.equal(outputs.log_probs, rounds[-1])
    assert outputs.log_charge is None, "no sector head: no charges"
    for log_probs in rounds:
        np.testing.assert_allclose(log_probs.exp().sum(dim=1).numpy(), 1.0, atol=1e-5)
        assert torch.all(log_probs[300:, 5:] == float("-inf")), "5-robot instance: no robot 6+"
    assert not torch.equal(rounds[1], rounds[0])
    with pytest.raises(ValueError, match="no equity rounds"):
        PolicyNetwork(PolicyConfig(hidden_dim=16, num_layers=2)).forward_rounds(batch, rounds=1)
