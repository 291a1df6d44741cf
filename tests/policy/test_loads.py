"""The capacity mask: policy allocations keep each shipment on one robot and never hold more
than a robot's capacity (deliveries summed, pickups summed, a shipment's amount), with the
skill mask's fallback for a unit that fits nowhere; a migrated checkpoint reads no loads."""

from pathlib import Path

import numpy as np
import pytest

from service.core import Constraints, Problem
from service.core.constraints import within
from service.core.generators import random_shipments
from service.core.normalize import normalize
from service.policy.checkpoint import load_policy, random_checkpoint
from service.policy.fleet import carried
from service.policy.loads import capacity_fit, held_loads
from service.policy.network import PolicyConfig

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    directory = tmp_path_factory.mktemp("loads")
    config = PolicyConfig(hidden_dim=16, num_layers=2, rounds=1, start="baseline", sector_head=True)
    random_checkpoint(directory, config, seed=3)
    return load_policy(directory)


def _deliveries(seed: int, n: int = 40, m: int = 4, dims: int = 2) -> Problem:
    """Plain tasks of 1 tote each in every dimension, integer capacities that hold them all
    with a little room: first-fit always finds a robot, so nothing falls back."""
    rng = np.random.default_rng(seed)
    tasks = rng.random((n, 2))
    depots = np.repeat(rng.random((1, 2)), m, axis=0)
    capacity = np.full((m, dims), float(np.ceil(n / (m - 1))) + 1.0)
    capacity[0] = 2.0  # one small robot: the mask has work to do
    capacity[1, dims - 1] = np.inf  # unlimited in one dimension
    rules = Constraints(m, n, capacity=capacity, delivery=np.ones((n, dims)))
    return Problem(depots, tasks, constraints=rules)


def _keeps_conditions(problem: Problem, allocation: np.ndarray, fallback=None) -> bool:
    rules = problem.constraints
    counted = np.ones(problem.num_tasks, dtype=bool) if fallback is None else ~fallback
    plain = (rules.role == 0) & counted
    drop, load = carried(problem)
    m, dims = problem.num_robots, rules.num_dimensions
    held_drop, held_load = np.zeros((m, dims)), np.zeros((m, dims))
    np.add.at(held_drop, allocation[plain], drop[plain])
    np.add.at(held_load, allocation[plain], load[plain])
    ok = within(held_drop, rules.capacity).all() and within(held_load, rules.capacity).all()
    pickups = np.flatnonzero((rules.role == 1) & counted)
    ok &= within(rules.amount[pickups], rules.capacity[allocation[pickups]]).all()
    return bool(ok)


def _pairs_together(problem: Problem, allocation: np.ndarray) -> bool:
    pair = problem.constraints.pair
    paired = pair >= 0
    return bool((allocation[paired] == allocation[pair[paired]]).all())


@pytest.mark.parametrize("seed", range(3))
def test_greedy_and_sampled_allocations_never_exceed_a_capacity(policy, seed):
    """Deliveries in two dimensions (one robot small, one unlimited in a dimension): every
    proposal of a random-weight network holds at most each robot's capacity."""
    problem = _deliveries(seed)
    proposals = policy.propose(problem, 6, seed)
    assert len(proposals) >= 2
    for allocation in proposals:
        assert _keeps_conditions(problem, allocation)
        assert within(held_loads(problem, allocation)[0], problem.constraints.capacity).all()


@pytest.mark.parametrize("capacity", [1.0, 3.0, np.inf])
def test_a_shipment_stays_on_one_robot_that_can_carry_it(policy, capacity):
    """Shipments (capacity 1, 3, unlimited; one robot that carries nothing): both nodes on
    one robot, never one whose capacity is below the amount."""
    problem = random_shipments(np.random.default_rng(4), 25, 4, capacity)
    rules = problem.constraints
    cap = rules.capacity.copy()
    cap[2] = 0.0
    problem = problem.with_constraints(
        Constraints(4, problem.num_tasks, capacity=cap, amount=rules.amount, pair=rules.pair)
    )
    for allocation in policy.propose(problem, 4, 1):
        assert _pairs_together(problem, allocation)
        assert _keeps_conditions(problem, allocation)
        assert not (allocation == 2).any()


def test_random_loads_keep_the_conditions_outside_the_fallback():
    """Random deliveries and pickups in two dimensions against random capacities, random
    decoder scores: what fits nowhere falls back (left where it was, not counted), and
    everything else keeps every robot's capacity."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        n, m = 30, 3
        problem = Problem(
            rng.random((m, 2)),
            rng.random((n, 2)),
            constraints=Constraints(
                m,
                n,
                capacity=rng.integers(2, 12, size=(m, 2)).astype(float),
                delivery=rng.integers(0, 3, size=(n, 2)).astype(float),
                pickup=rng.integers(0, 3, size=(n, 2)).astype(float),
            ),
        )
        scores = np.log(rng.dirichlet(np.ones(m), size=n))
        start = rng.integers(0, m, size=n)
        fit = capacity_fit(problem, start, scores, normalize(problem))
        assert _keeps_conditions(problem, fit.allocation, fit.fallback)
        assert (fit.allocation[fit.fallback] == start[fit.fallback]).all()


def test_a_task_over_every_capacity_falls_back_and_the_rest_fit():
    """One delivery larger than every robot: it keeps its robot (the insertion leaves it out
    and says why); the others are fitted."""
    depots = np.zeros((2, 2))
    tasks = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    rules = Constraints(2, 3, capacity=[[2.0], [2.0]], delivery=[[5.0], [1.0], [2.0]])
    problem = Problem(depots, tasks, constraints=rules)
    scores = np.log(np.array([[0.9, 0.1], [0.8, 0.2], [0.7, 0.3]]))
    fit = capacity_fit(problem, np.array([0, 0, 0]), scores, normalize(problem))
    assert fit.fallback.tolist() == [True, False, False]
    assert fit.allocation.tolist() == [0, 0, 1]  # the second goes first: more confident


def test_the_shipped_model_reads_no_loads_and_a_new_checkpoint_does(policy):
    """The release (migrated on loading) has zero weights on the load inputs and says so;
    a format 4 checkpoint reads them."""
    shipped = load_policy(ROOT / "model_store" / "gnpn")
    assert not shipped.reads_loads and policy.reads_loads


@pytest.mark.parametrize("kind", ["shipments", "deliveries"])
def test_a_shifted_scaled_rotated_copy_gets_the_same_masked_allocation(kind):
    """The load columns and the capacity mask keep the frame's invariance: a transformed copy
    of a shipment or a capacitated delivery problem gets the same allocations."""
    import torch

    from service.policy.network import PolicyNetwork
    from service.policy.policy import GnpnPolicy

    torch.manual_seed(3)
    network = PolicyNetwork(PolicyConfig(hidden_dim=32, num_layers=3, neighbours=5))
    with torch.no_grad():  # sharp logits: a stable argmax under float noise
        network.key.weight.mul_(20.0)
    policy = GnpnPolicy(network, {"version": "test"})
    assert policy.reads_loads
    for seed in range(3):
        if kind == "shipments":
            problem = random_shipments(np.random.default_rng(seed), 30, 5, 2.0)
        else:
            problem = _deliveries(seed, n=50, m=5)
        moved = problem.transformed(shift=(1234.5, -77.0), scale=350.0, angle=2.1)
        original = policy.propose(problem, 0, 0)[0]
        assert _keeps_conditions(problem, original) and _pairs_together(problem, original)
        np.testing.assert_array_equal(policy.propose(moved, 0, 0)[0], original)
