"""The gnPN network: probabilities over robots for any fleet, and exact invariance."""

import numpy as np
import pytest
import torch

from service.core import Problem, instance_set, normalize
from service.policy.features import build_batch
from service.policy.network import (
    DECODER_CHUNK_BYTES,
    PolicyConfig,
    PolicyNetwork,
    chunk_rows,
)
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
        log_probs = network(batch)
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
        together = network(build_batch(graphs, CONFIG.neighbours))
        alone = [network(build_batch([g], CONFIG.neighbours)) for g in graphs]
    np.testing.assert_allclose(together[:30].numpy(), alone[0].numpy(), atol=1e-5)
    np.testing.assert_allclose(together[30:].numpy(), alone[1].numpy(), atol=1e-5)


@pytest.mark.parametrize("fleet", ["single", "multi", "mixed"])
def test_shifted_scaled_rotated_copy_gets_the_same_allocation(policy, fleet):
    """Graph normalization makes the allocation independent of the map's frame (paper §4.2)."""
    for seed in range(5):
        problem = instance_set(60, 6, 1, seed, fleet=fleet)[0]
        moved = problem.transformed(shift=(1234.5, -77.0), scale=350.0, angle=2.1)
        original = policy.propose(problem, 0, 0)[0]
        np.testing.assert_array_equal(policy.propose(moved, 0, 0)[0], original)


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
def test_degenerate_problems_get_a_valid_allocation(policy, depots, tasks):
    """Empty, tiny and coincident inputs give one robot index in range per task."""
    problem = Problem(depots, tasks)
    allocation = policy.propose(problem, 3, 0)[0]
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


def _chunking_cases():
    from service.core import random_problem

    rng = np.random.default_rng(11)
    return [random_problem(rng, n, m, "single") for n, m in ((300, 40), (97, 5))]


@pytest.mark.parametrize("network_kind", ["random small network", "shipped model"])
def test_chunked_decoder_equals_unchunked_bit_for_bit(network_kind):
    """Building the decoder's (tasks x robots x d) keys in chunks gives exactly the unchunked
    log-probabilities and greedy allocations, for a random small network and the shipped one."""
    from service.core.normalize import normalize
    from service.factory import build_allocator
    from service.policy.features import build_batch

    if network_kind == "shipped model":
        network = build_allocator("gnpn").network
    else:
        torch.manual_seed(0)
        network = PolicyNetwork(PolicyConfig(hidden_dim=16, num_layers=2)).eval()
    batch = build_batch([normalize(p) for p in _chunking_cases()], network.config.neighbours)
    with torch.inference_mode():
        network.decoder_chunk_bytes = 1 << 40  # one chunk
        whole = network(batch)
        # chunks of MIN_CHUNK_ROWS (16) tasks and of ~100 tasks
        for budget in (1, 100 * 40 * network.config.hidden_dim * 4):
            network.decoder_chunk_bytes = budget
            chunked = network(batch)
            assert torch.equal(chunked, whole)
            assert torch.equal(chunked.argmax(dim=1), whole.argmax(dim=1))
    network.decoder_chunk_bytes = DECODER_CHUNK_BYTES


def test_decoder_chunks_bound_the_gathered_keys():
    """At the caps (500 robots, d = 128) a chunk holds at most DECODER_CHUNK_BYTES of keys."""
    rows = chunk_rows(500, 128, DECODER_CHUNK_BYTES)
    assert rows * 500 * 128 * 4 <= DECODER_CHUNK_BYTES and rows >= 16
