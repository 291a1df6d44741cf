"""Training over the fleet's families: every family builds valid instances, the config refuses
unknown ones, the rewards use the problem's own metric and a run steps through them all."""

import dataclasses

import numpy as np
import pytest

from service.core import Constraints, InvalidParameterError, Problem
from service.core.objective import Objective
from service.policy.network import PolicyConfig
from service.training.families import FAMILIES, family_problem
from service.training.rewards import RewardComputer
from service.training.trainer import TrainConfig, Trainer, draw_instances

FLEET = TrainConfig(
    batch_size=len(FAMILIES),
    samples=2,
    imitation_steps=0,
    rl_steps=2,
    eval_every=1000,
    eval_instances=4,
    save_every=1000,
    reward_workers=0,
    families=tuple((name, 1.0) for name in FAMILIES),
    sizes=((12, 3), (30, 4)),
    curriculum=((0, 12),),
    architecture=PolicyConfig(
        hidden_dim=16, num_layers=2, neighbours=4, rounds=1, start="baseline", sector_head=True
    ),
)


@pytest.mark.parametrize("family", FAMILIES)
def test_each_family_builds_its_rule_on_a_problem_of_the_asked_size(family):
    """The family's rule is there (a matrix, other ends, limits, windows, skills ...)."""
    problem = family_problem(np.random.default_rng(0), family, 25, 4)
    assert (problem.num_tasks, problem.num_robots) == (25, 4)
    rules = problem.constraints
    expected = {
        "plain": True,
        "multi-depot": len(np.unique(problem.depots, axis=0)) == 4,
        "speeds": not (rules.speed == 1).all(),
        "service": rules.service_time.any(),
        "range": rules.has_limits,
        "open": problem.open_tour.all(),
        "start-end": problem.free_ends and not problem.open_tour.any(),
        "skills": rules.has_skills,
        "windows": rules.has_windows,
        "warehouse": problem.costs is not None and problem.costs.symmetric,
        "one-way": problem.costs is not None and not problem.costs.symmetric,
        "shipments": rules.loaded,
    }
    assert expected[family]


def test_an_unknown_family_or_weight_is_refused():
    """Families are named from FAMILIES with positive weights."""
    with pytest.raises(InvalidParameterError, match="family"):
        dataclasses.replace(FLEET, families=(("teleport", 1.0),))
    with pytest.raises(InvalidParameterError, match="family"):
        dataclasses.replace(FLEET, families=(("plain", 0.0),))


def test_the_curriculum_caps_the_sizes_reinforce_draws():
    """A stage's largest n keeps larger listed sizes out of the batch."""
    rng = np.random.default_rng(4)
    drawn = draw_instances(rng, FLEET, 20, largest_n=12)
    assert {p.num_tasks for p in drawn} == {12}
    assert {p.num_tasks for p in draw_instances(rng, FLEET, 40)} == {12, 30}


def test_rewards_are_on_durations_and_penalize_a_broken_range():
    """Speeds halve a robot's travel time; a range limit below the route adds its excess."""
    depots = np.zeros((2, 2))
    tasks = np.array([[1.0, 0.0], [0.0, 1.0]])
    plain = Problem(depots, tasks)
    fast = plain.with_constraints(Constraints(2, 2, speed=[2.0, 2.0]))
    short = plain.with_constraints(Constraints(2, 2, max_distance=[1.5, 1.5]))
    allocation = np.array([[0, 1]])
    rewards = RewardComputer(Objective(1.0))
    [base], [halved], [penalized] = (
        rewards.costs([p], [allocation])[0] for p in (plain, fast, short)
    )
    assert base == pytest.approx(2.0) and halved == pytest.approx(1.0)
    assert penalized == pytest.approx(2.0 + 2 * 0.5)


def test_a_run_reinforces_over_every_family(tmp_path):
    """Two REINFORCE steps on batches that hold every family finish with finite losses."""
    trainer = Trainer(FLEET, tmp_path / "run", quiet=True)
    try:
        records = [trainer.reinforce_step() for _ in range(2)]
    finally:
        trainer.close()
    assert all(np.isfinite(r["loss"]) and np.isfinite(r["cost"]) for r in records)


def test_shipments_are_rewarded_as_the_fast_path_plans_them():
    """A shipment split over two robots costs what the served plan makes of it (both nodes
    on the pickup's robot, pickup first), never a tour that breaks the precedence."""
    depots = np.zeros((2, 2))
    tasks = np.array([[1.0, 0.0], [2.0, 0.0]])
    rules = Constraints(2, 2, capacity=[[1.0], [1.0]], amount=[[1.0], [1.0]], pair=[1, 0])
    problem = Problem(depots, tasks, constraints=rules)
    [cost] = RewardComputer(Objective(1.0)).costs([problem], [np.array([[0, 1]])])
    assert cost[0] == pytest.approx(4.0)  # 0 -> 1 -> 2 -> 0 on robot 0, robot 1 idle


SHIPMENTS = dataclasses.replace(
    FLEET, batch_size=3, families=(("shipments", 1.0),), sizes=((12, 3), (21, 4))
)


def test_a_run_reinforces_on_shipments_and_capacities(tmp_path):
    """Smoke run of the shipments family: two REINFORCE steps on a fixed tiny config (both
    sizes, odd ones included) finish with finite losses and costs and move the load weights."""
    import torch

    from service.policy.fleet import NODE_LAYOUT

    trainer = Trainer(SHIPMENTS, tmp_path / "run", quiet=True)
    load_columns = [
        3 + k
        for k, name in enumerate(NODE_LAYOUT)
        if name.split(".")[1].rstrip("01") in ("capacity", "fill", "drop", "load")
        or "shipment" in name
        or "partner" in name
    ]
    before = trainer.network.state_dict()["project.0.weight"][:, load_columns].clone()
    try:
        records = [trainer.reinforce_step() for _ in range(2)]
    finally:
        trainer.close()
    assert all(np.isfinite(r["loss"]) and np.isfinite(r["cost"]) for r in records)
    after = trainer.network.state_dict()["project.0.weight"][:, load_columns]
    assert not torch.equal(before, after)


def test_fleet_weights_only_leaves_the_papers_problem_decoded_as_before(tmp_path):
    """With fleet_weights_only, REINFORCE steps move only the fleet inputs' weights: every
    other weight and the paper's columns of the projection are bit for bit unchanged."""
    import torch

    config = dataclasses.replace(FLEET, fleet_weights_only=True, learning_rate=1e-2)
    trainer = Trainer(config, tmp_path / "run", quiet=True)
    before = {k: v.clone() for k, v in trainer.network.state_dict().items()}
    try:
        for _ in range(2):
            trainer.reinforce_step()
    finally:
        trainer.close()
    after = trainer.network.state_dict()
    moved = {k for k in before if not torch.equal(before[k], after[k])}
    assert moved <= {"project.0.weight", "leg_weight"} and "project.0.weight" in moved
    assert torch.equal(before["project.0.weight"][:, :3], after["project.0.weight"][:, :3])


def test_the_release_run_state_from_before_fleet_inputs_still_loads():
    """model_store/gnpn-run (saved before fleet inputs existed) reads as a coordinates-only
    run; the shipped checkpoint started from it (its card says so) and, trained on the fleet
    inputs' weights only, computes what it does on the paper's problem."""
    from pathlib import Path

    import torch

    from service.core import instance_set
    from service.core.normalize import normalize
    from service.policy.checkpoint import load_network
    from service.policy.features import build_batch
    from service.training.run_state import load_run_network

    root = Path(__file__).resolve().parents[2] / "model_store"
    run = load_run_network(root / "gnpn-run")
    assert not run.config.fleet_inputs and run.config.input_dim == 3
    shipped, card = load_network(root / "gnpn")
    assert card["training"]["started_from"]["version"] == "20261219-s2-step5400"
    assert card["training"]["config"]["fleet_weights_only"]
    problem = instance_set(60, 5, 1, 2)[0]
    graph = normalize(problem)
    with torch.inference_mode():
        a = run(build_batch([graph], 10), 1)
        b = shipped(build_batch([graph], 10, [problem], True), 1)
    assert torch.equal(a.log_probs, b.log_probs) and torch.equal(a.log_charge, b.log_charge)


def _assert_decodes_like_the_shipped_model(run) -> None:
    """On the paper's problem the run's network computes what the shipped one does."""
    from pathlib import Path

    import torch

    from service.core import instance_set
    from service.core.normalize import normalize
    from service.policy.checkpoint import load_network
    from service.policy.features import build_batch

    shipped, _ = load_network(Path(__file__).resolve().parents[2] / "model_store" / "gnpn")
    problem = instance_set(60, 5, 1, 3)[0]
    graph = normalize(problem)
    batch = build_batch([graph], 10, [problem], True)
    with torch.inference_mode():
        a, b = run(batch, 1), shipped(batch, 1)
    assert torch.equal(a.log_probs, b.log_probs) and torch.equal(a.log_charge, b.log_charge)


def test_the_committed_fleet_run_state_loads_with_fleet_inputs():
    """model_store/gnpn-run/fleet is a format 3 run: its model has fleet inputs, and on the
    paper's problem (fleet_weights_only) it decodes as the shipped model."""
    from pathlib import Path

    from service.training.run_state import load_run_network, read_run_config

    root = Path(__file__).resolve().parents[2] / "model_store"
    config = read_run_config(root / "gnpn-run" / "fleet")
    assert config["fleet_weights_only"] and config["families"]
    run = load_run_network(root / "gnpn-run" / "fleet")
    assert run.config.fleet_inputs
    _assert_decodes_like_the_shipped_model(run)


def test_the_format_3_fleet_run_resumes_at_format_4s_width(tmp_path):
    """model_store/gnpn-run/fleet (saved at format 3's width) resumes as a format 4 run: its
    model, baseline and Adam moments are widened, the stored columns moved to their format 4
    places and zeros on every load and pairing column."""
    import shutil
    from pathlib import Path

    import safetensors.torch
    import torch

    from service.policy.checkpoint import FORMAT_3_INPUT_DIM
    from service.policy.fleet import FORMAT_3_LAYOUT, FORMAT_3_SLOTS, NODE_LAYOUT
    from service.policy.network import FLEET_INPUT_DIM

    root = Path(__file__).resolve().parents[2] / "model_store" / "gnpn-run" / "fleet"
    run_dir = tmp_path / "fleet"
    shutil.copytree(root, run_dir)
    trainer = Trainer.resume(run_dir, quiet=True, reward_workers=0, eval_instances=2)
    try:
        weight = trainer.network.state_dict()["project.0.weight"]
        assert weight.shape[1] == FLEET_INPUT_DIM
        assert trainer.baseline.network.state_dict()["project.0.weight"].shape == weight.shape
        for slots in trainer.optimizer.state.values():
            for value in slots.values():
                assert value.ndim == 0 or value.shape[-1] != FORMAT_3_INPUT_DIM
        stored = safetensors.torch.load_file(str(root / "state.safetensors"))
        raw = stored["model.project.0.weight"]
        assert torch.equal(weight[:, :3], raw[:, :3])
        place = {name: 3 + k for k, name in enumerate(NODE_LAYOUT)}
        kept = set()
        for k, name in enumerate(FORMAT_3_LAYOUT):
            if name not in FORMAT_3_SLOTS:
                assert torch.equal(weight[:, place[name]], raw[:, 3 + k])
                kept.add(place[name])
        new = [c for c in range(3, FLEET_INPUT_DIM) if c not in kept]
        assert len(new) == FLEET_INPUT_DIM - 3 - (len(FORMAT_3_LAYOUT) - len(FORMAT_3_SLOTS))
        assert not weight[:, new].any()
        assert trainer.step == 240
    finally:
        trainer.close()


def test_the_committed_load_run_state_reads_loads_and_leaves_the_papers_problem_alone():
    """model_store/gnpn-run/loads is a format 4 run with the shipments family: its model has
    the load inputs, and on the paper's problem (fleet_weights_only) it decodes as the
    shipped model."""
    from pathlib import Path

    from service.policy.network import FLEET_INPUT_DIM
    from service.training.run_state import load_run_network, read_run_config

    root = Path(__file__).resolve().parents[2] / "model_store"
    config = read_run_config(root / "gnpn-run" / "loads")
    assert config["fleet_weights_only"] and ["shipments", 3.0] in config["families"]
    run = load_run_network(root / "gnpn-run" / "loads")
    assert run.config.input_dim == FLEET_INPUT_DIM
    _assert_decodes_like_the_shipped_model(run)
