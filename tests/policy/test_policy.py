"""GnpnPolicy: on a fleet the fleet-blind reading's greedy allocation competes, on the paper's
problem nothing extra is decoded, and a network reads loads only if it weighs them."""

import copy

import numpy as np
import pytest
import torch

from service.core import Problem, instance_set
from service.factory import build_solver
from service.policy.checkpoint import load_policy, random_checkpoint
from service.policy.fleet import LOAD_COLUMNS, NODE_LAYOUT
from service.policy.network import PAPER_INPUT_DIM, PolicyConfig
from service.policy.policy import GnpnPolicy
from service.routing import LKHSolver
from service.solver import SolveOptions

ARCHITECTURE = {"rounds": 2, "start": "baseline", "sector_head": True}


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    directory = tmp_path_factory.mktemp("fleet-reading")
    random_checkpoint(directory, PolicyConfig(hidden_dim=16, num_layers=2, **ARCHITECTURE), 5)
    policy = load_policy(directory)
    with torch.no_grad():  # weights that read the fleet strongly enough to change allocations
        policy.network.project[0].weight[:, PAPER_INPUT_DIM:] *= 50.0
        policy.network.leg_weight.fill_(3.0)
    return policy


def _blind_copy(policy: GnpnPolicy) -> GnpnPolicy:
    """The same network with zero weights on every fleet column and leg term: it reads any
    fleet as the paper's problem."""
    network = copy.deepcopy(policy.network)
    with torch.no_grad():
        network.project[0].weight[:, PAPER_INPUT_DIM:] = 0.0
        network.leg_weight.zero_()
    return GnpnPolicy(network, policy.card, blind_rival=False, fleet_decoding=False)


def _start_end(seed: int) -> Problem:
    # robots at their own depots: a shared depot's sector cut moves little with the fleet
    rng = np.random.default_rng(seed)
    plain = instance_set(60, 4, 1, seed, "multi")[0]
    return Problem(plain.depots, plain.tasks, ends=rng.random((4, 2)))


def _open_multi_depot(seed: int) -> Problem:
    plain = instance_set(60, 4, 1, seed, "multi")[0]
    return Problem(plain.depots, plain.tasks, open_tour=np.ones(4, dtype=bool))


@pytest.mark.parametrize("build", [_start_end, _open_multi_depot])
def test_a_fleet_problem_also_gets_the_blind_readings_greedy_allocation(policy, build):
    """The proposals hold the fleet reading's greedy allocation first and, unless they are the
    same, the one the network decodes with its fleet weights zeroed, then the samples."""
    rivals = 0
    for seed in range(3):
        problem = build(seed)
        reading = GnpnPolicy(policy.network, policy.card, blind_rival=False)
        greedy = reading.propose(problem, 0, seed)[0]
        blind = _blind_copy(policy).propose(problem, 0, seed)[0]
        proposals = policy.propose(problem, 0, seed)
        assert np.array_equal(proposals[0], greedy)
        if np.array_equal(greedy, blind):
            assert len(proposals) == 1
        else:
            assert len(proposals) == 2 and np.array_equal(proposals[1], blind)
            rivals += 1
        sampled = policy.propose(problem, 4, seed)
        assert [p.tobytes() for p in sampled[: len(proposals)]] == [p.tobytes() for p in proposals]
        assert len({p.tobytes() for p in sampled}) == len(sampled)  # no repeats
    assert rivals > 0, "the random weights read the fleet: some blind allocation differs"


def test_the_papers_problem_decodes_one_greedy_allocation(policy):
    """Every fleet column is zero there: the blind reading would repeat the greedy one, so it
    is not decoded."""
    for problem in instance_set(50, 5, 3, 1, "mixed"):
        assert len(policy.propose(problem, 0, 0)) == 1


def test_the_policy_alone_is_never_worse_than_its_blind_reading(policy):
    """Served without the companion and the insertion (GNPN_COMPANION=false), the answer on a
    fleet ranks at least as well as the blind network's own answer."""
    tours = LKHSolver()
    alone = {"tour_solver": tours, "refine": False, "companion": False, "construction": False}
    served = build_solver(policy, **alone)
    blind = build_solver(_blind_copy(policy), **alone)
    for seed in range(3):
        problem = _start_end(seed)
        ours = served.solve(problem, SolveOptions()).objective
        assert ours <= blind.solve(problem, SolveOptions()).objective + 1e-9


def test_a_network_with_zero_load_weights_reads_no_loads(policy):
    """``reads_loads`` asks the weights, not the format: zero weights on every load and pairing
    column cannot tell a shipment from a task, so the solver gives it unit points."""
    assert policy.reads_loads
    network = copy.deepcopy(policy.network)
    index = [PAPER_INPUT_DIM + NODE_LAYOUT.index(name) for name in LOAD_COLUMNS]
    with torch.no_grad():
        network.project[0].weight[:, index] = 0.0
    assert not GnpnPolicy(network, policy.card).reads_loads
    assert len(LOAD_COLUMNS) == 14 and len(set(LOAD_COLUMNS)) == 14
