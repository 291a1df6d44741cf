"""The trainer: Algorithm 1 steps, logs, resumable state, export, and DDP scale-out."""

import dataclasses
import hashlib
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from service.core import InvalidParameterError, Problem
from service.core.normalize import normalize
from service.core.objective import Objective
from service.policy.checkpoint import load_policy
from service.policy.network import PolicyConfig
from service.training.rewards import RewardComputer
from service.training.teacher import teacher_labels
from service.training.trainer import TrainConfig, Trainer, paired_one_sided_p

TINY = TrainConfig(
    n_min=8,
    n_max=16,
    m_min=2,
    m_max=4,
    batch_size=3,
    samples=3,
    imitation_steps=3,
    imitation_batch_size=4,
    rl_steps=4,
    eval_every=2,
    eval_instances=6,
    save_every=1000,
    reward_workers=0,
    architecture=PolicyConfig(hidden_dim=16, num_layers=2, neighbours=4),
)


def _weights_digest(network) -> str:
    digest = hashlib.sha256()
    for key, value in sorted(network.state_dict().items()):
        digest.update(key.encode() + value.numpy().tobytes())
    return digest.hexdigest()


def test_reward_is_the_objective_of_the_lkh_routed_allocation():
    """Eq. 10 on LKH tours: two robots at one depot, one task each, known lengths."""
    problem = Problem([[0, 0], [0, 0]], [[3, 4], [0, 1]])
    costs = RewardComputer(Objective(0.9)).costs([problem], [np.array([[0, 1], [0, 0]])])[0]
    # [0,1]: tours 10 and 2 -> 0.9*10 + 0.1*6 = 9.6 ; [0,0]: robot 0 does 3-4 and 0-1
    both = 5 + np.hypot(3, 3) + 1
    np.testing.assert_allclose(costs, [9.6, 0.9 * both + 0.1 * both / 2])


def test_paired_test_flags_only_a_clearly_better_candidate():
    """A consistent improvement is significant; noise around zero is not."""
    rng = np.random.default_rng(0)
    base = rng.uniform(2, 3, 64)
    assert paired_one_sided_p(base - 0.05, base) < 1e-6
    assert paired_one_sided_p(base + rng.normal(0, 0.05, 64), base) > 0.05


def test_teacher_labels_follow_the_sweep_sectors_in_the_canonical_frame():
    """With one depot, labels are equal-count sectors: each robot gets n/m tasks."""
    angles = np.linspace(0, 2 * np.pi, 12, endpoint=False) + 0.1
    tasks = np.c_[np.cos(angles), np.sin(angles)]
    labels = teacher_labels(normalize(Problem([[0.0, 0.0]] * 3, tasks)))
    assert sorted(np.bincount(labels, minlength=3)) == [4, 4, 4]
    # Contiguous sectors: going round the circle the label changes exactly 3 times.
    assert int((labels != np.roll(labels, 1)).sum()) == 3


def test_training_logs_every_step_and_exports_a_loadable_checkpoint(tmp_path):
    """A short run writes one JSONL line per step (both phases) and a strict checkpoint."""
    trainer = Trainer(TINY, tmp_path / "run", quiet=True)
    trainer.run()
    log = (tmp_path / "run" / "log.jsonl").read_text()
    records = [json.loads(line) for line in log.splitlines()]
    assert [r["step"] for r in records] == list(range(1, 8))
    assert {r["phase"] for r in records} == {"imitation", "reinforce"}
    assert all(np.isfinite(r["loss"]) for r in records)
    evaluated = [r for r in records if "p_value" in r]
    assert [r["step"] for r in evaluated] == [4, 6]
    card = trainer.export(tmp_path / "model", {"table": 1})
    trainer.close()
    policy = load_policy(tmp_path / "model")
    assert policy.card["training"]["steps"] == 7 and card["evaluation"] == {"table": 1}
    assert policy.card["training"]["hardware"]["cpu_count"] == os.cpu_count()


def test_resumed_run_equals_an_uninterrupted_run(tmp_path):
    """Stop after 5 steps, resume, finish: the weights equal those of one straight run."""
    straight = Trainer(TINY, tmp_path / "a", quiet=True)
    straight.run()
    expected = _weights_digest(straight.network)
    straight.close()
    first = Trainer(TINY, tmp_path / "b", quiet=True)
    first.run(until_step=5)
    first.save_state()
    first.close()
    resumed = Trainer.resume(tmp_path / "b", quiet=True)
    assert resumed.step == 5
    resumed.run()
    assert _weights_digest(resumed.network) == expected
    resumed.close()


def test_a_resume_on_another_evaluation_set_re_evaluates_the_baseline(tmp_path):
    """The baseline's cached evaluation costs survive a plain resume; a resume that draws
    another evaluation set (here n_max 16 -> 20) drops them, so they are recomputed on it."""
    first = Trainer(TINY, tmp_path / "run", quiet=True)
    first.run(until_step=5)  # the REINFORCE evaluation at step 4 caches the baseline's costs
    first.save_state()
    cached = first.baseline.costs.copy()
    first.close()
    same = Trainer.resume(tmp_path / "run", quiet=True)
    np.testing.assert_array_equal(same.baseline.costs, cached)
    same.close()
    other = Trainer.resume(tmp_path / "run", quiet=True, n_max=20)
    assert other.baseline.costs is None
    fresh = other.baseline.evaluation_costs()
    assert fresh.shape == cached.shape and not np.array_equal(fresh, cached)
    other.close()


def test_fixed_seed_reproduces_a_run(tmp_path):
    """Two runs with the same seed end with identical weights."""
    digests = []
    for name in ("x", "y"):
        trainer = Trainer(TINY, tmp_path / name, quiet=True)
        trainer.run()
        digests.append(_weights_digest(trainer.network))
        trainer.close()
    assert digests[0] == digests[1]


def _free_port() -> int:
    """A loopback port nobody listens on now (a fixed one collides with a parallel run)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# Generous bounds that only catch a hang (measured: ~35 s on a loaded 2-core machine).
@pytest.mark.timeout(900)
def test_two_ddp_processes_hold_identical_weights(tmp_path):
    """torchrun with 2 gloo processes: after a few steps both ranks hold the same weights."""
    worker = Path(__file__).with_name("ddp_worker.py")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(Path.cwd())}
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "torch.distributed.run",
            "--nproc_per_node",
            "2",
            "--master_port",
            str(_free_port()),
            str(worker),
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=840,
        env=env,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    rank0 = (tmp_path / "rank0.sha256").read_text()
    rank1 = (tmp_path / "rank1.sha256").read_text()
    assert rank0 == rank1
    # And training moved them away from the shared initialization.
    torch.manual_seed(TINY.seed)
    from service.policy.network import PolicyNetwork

    assert _weights_digest(PolicyNetwork(PolicyConfig(16, 2, 4))) != rank0


def test_teacher_shards_round_trip_without_pickle_and_resume(tmp_path):
    """Refined teacher data: valid problems with one robot label per task, drawn from the spec,
    and a rerun keeps the shards on disk instead of recomputing them."""
    from service.training.teacher import TeacherSpec, generate_teacher_shards, load_refined_dataset

    spec = TeacherSpec(n_min=8, n_max=14, m_max=3, min_ms=30, max_ms=30)
    directory = tmp_path / "teacher"
    assert generate_teacher_shards(directory, 3, seed=4, spec=spec, shard_size=2) == 3
    assert sorted(p.name for p in directory.iterdir()) == ["shard-0000.npz", "shard-0001.npz"]
    items = load_refined_dataset(directory)
    assert len(items) == 3
    for k, (problem, labels) in enumerate(items):
        _, n, m, _, time_ms, _ = spec.job(4, k)
        assert (problem.num_tasks, problem.num_robots, time_ms) == (n, m, 30)
        assert labels.shape == (n,) and ((labels >= 0) & (labels < m)).all()
    assert generate_teacher_shards(directory, 3, seed=4, spec=spec, shard_size=2) == 0


def test_teacher_spec_draws_sizes_across_the_range_with_time_growing_in_n():
    """Log-uniform n over [20, 1000], fleets within the cap, search time 4 ms per task."""
    from service.training.teacher import TeacherSpec

    spec = TeacherSpec()
    jobs = [spec.job(1, k) for k in range(400)]
    sizes = np.array([j[1] for j in jobs])
    assert sizes.min() >= 20 and sizes.max() <= 1000
    assert 0.3 < np.mean(sizes < 141) < 0.7, "half the draws below the geometric midpoint"
    assert all(2 <= m <= min(20, max(5, n // 5)) for _, n, m, *_ in jobs)
    assert all(t == min(4000, max(300, 4 * n)) for _, n, _, _, t, _ in jobs)
    assert spec.job(1, 7) == jobs[7], "a job depends only on (seed, index)"


def test_imitation_on_teacher_data_with_rounds_and_a_curriculum(tmp_path):
    """A run with equity rounds imitates shard data through the curriculum: the log records
    both rounds' accuracy and stays within the stage's sizes."""
    from service.training.teacher import TeacherSpec, generate_teacher_shards

    spec = TeacherSpec(n_min=8, n_max=40, m_max=3, min_ms=20, max_ms=20)
    generate_teacher_shards(tmp_path / "teacher", 12, seed=2, spec=spec)
    config = dataclasses.replace(
        TINY,
        teacher_dataset=str(tmp_path / "teacher"),
        curriculum=((0, 20), (2, 40)),
        imitation_task_budget=60,
        rl_steps=0,
        architecture=PolicyConfig(hidden_dim=16, num_layers=2, neighbours=4, rounds=2),
    )
    trainer = Trainer(config, tmp_path / "run", quiet=True)
    trainer.run()
    records = [
        json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()
    ]
    assert [r["step"] for r in records] == [1, 2, 3]
    assert all(r["largest_n"] <= 20 for r in records[:2])
    assert all(
        0.0 <= r["accuracy"] <= 1.0 and 0.0 <= r["accuracy_first_round"] <= 1.0 for r in records
    )
    assert "eval_cost" in records[-1]
    # an evaluation's own time is logged beside the training steps' wall time
    assert all(("eval_s" in r) == ("eval_cost" in r) for r in records)
    # a tiny evaluation on a fast machine may round to 0.0: the value's presence and sign are
    # pinned, never its size (no verdict here may depend on the machine's speed)
    assert all(
        isinstance(r["eval_s"], float) and r["eval_s"] >= 0 for r in records if "eval_s" in r
    )
    trainer.close()


def test_a_run_can_start_from_a_served_checkpoints_weights(tmp_path):
    """--init-from: the run's model and baseline both start as the checkpoint's network."""
    from service.policy.checkpoint import random_checkpoint

    random_checkpoint(tmp_path / "ckpt", TINY.architecture, seed=9)
    trainer = Trainer(TINY, tmp_path / "run", quiet=True)
    trainer.initialize_from(tmp_path / "ckpt")
    expected = _weights_digest(load_policy(tmp_path / "ckpt").network)
    assert _weights_digest(trainer.network) == expected
    assert _weights_digest(trainer.baseline.network) == expected
    trainer.close()


def test_a_card_names_the_checkpoint_its_run_started_from(tmp_path):
    """The exported card's ``started_from`` holds the parent checkpoint's version, weights and
    training, also after the run was saved and resumed (so steps and hours add up)."""
    from service.policy.checkpoint import random_checkpoint, read_card

    random_checkpoint(tmp_path / "ckpt", TINY.architecture, seed=9)
    parent = read_card(tmp_path / "ckpt")
    trainer = Trainer(TINY, tmp_path / "run", quiet=True)
    trainer.initialize_from(tmp_path / "ckpt")
    (tmp_path / "run").mkdir()
    trainer.save_state()
    trainer.close()
    resumed = Trainer.resume(tmp_path / "run", quiet=True)
    card = resumed.export(tmp_path / "out")
    resumed.close()
    origin = card["training"]["started_from"]
    assert origin["version"] == parent["version"]
    assert origin["weights_sha256"] == parent["weights_sha256"]
    assert origin["steps"] == parent["training"]["steps"] == 0
    assert read_card(tmp_path / "out")["training"]["started_from"] == origin


@pytest.mark.parametrize(
    "change, match",
    [
        ({"n_min": 0}, "n_min"),
        ({"n_min": 50, "n_max": 40}, "n_max"),
        ({"fleet_weights": (0.5, 0.5, 0.5)}, "fleet_weights"),
        ({"fleet_weights": (1.0, -0.5, 0.5)}, "fleet_weights"),
        ({"learning_rate": 0.0}, "learning_rate"),
        ({"learning_rate": float("nan")}, "learning_rate"),
        ({"makespan_weight": 1.5}, "makespan_weight"),
        ({"significance": 1.0}, "significance"),
        ({"eval_instances": 1}, "eval_instances"),
        ({"samples": True}, "samples"),
        ({"lkh_max_trials": 0}, "lkh_max_trials"),
        ({"sizes": ((50, 0),)}, "size"),
        ({"sizes": ((50, 5, 1),)}, "size"),
        ({"sizes": ((50.0, 5),)}, "size"),
        ({"clustered_fraction": 1.5}, "clustered_fraction"),
        ({"centre_advantages": 1}, "centre_advantages"),
    ],
)
def test_train_config_refuses_bad_values(change, match):
    """Every out-of-range or mistyped TrainConfig field is refused, naming the field."""
    with pytest.raises(InvalidParameterError, match=match):
        dataclasses.replace(TINY, **change)


def test_sizes_draw_only_the_listed_pairs_and_clustered_fraction_sets_the_layout():
    """With ``sizes`` every drawn instance has one of the listed (n, m), each of them drawn;
    with clustered_fraction 1 the tasks are the clustered generator's, at 0 the uniform one's."""
    from service.core.generators import Fleet, TaskLayout, random_problem
    from service.training.trainer import draw_instances

    config = dataclasses.replace(TINY, sizes=((50, 5), (200, 10)), fleet_weights=(1.0, 0, 0))
    drawn = draw_instances(np.random.default_rng(3), config, 40)
    pairs = [(p.num_tasks, p.num_robots) for p in drawn]
    assert set(pairs) == {(50, 5), (200, 10)}
    assert 10 <= pairs.count((50, 5)) <= 30
    for fraction, layout in ((1.0, TaskLayout.CLUSTERED), (0.0, TaskLayout.UNIFORM)):
        config = dataclasses.replace(TINY, sizes=((30, 3),), clustered_fraction=fraction)
        config = dataclasses.replace(config, fleet_weights=(1.0, 0, 0))
        rng = np.random.default_rng(5)
        (problem,) = draw_instances(rng, config, 1)
        replay = np.random.default_rng(5)
        replay.choice(3, p=np.asarray(config.fleet_weights))
        replay.integers(1)
        if fraction > 0:
            replay.random()
        expected = random_problem(replay, 30, 3, Fleet.SINGLE, layout)
        np.testing.assert_array_equal(problem.tasks, expected.tasks)


def test_sizes_change_the_evaluation_key():
    """A run whose sizes or clustered share change evaluates on another set (the resume then
    re-evaluates its baseline)."""
    assert dataclasses.replace(TINY, sizes=((50, 5),)).evaluation_key() != TINY.evaluation_key()
    changed = dataclasses.replace(TINY, clustered_fraction=0.2)
    assert changed.evaluation_key() != TINY.evaluation_key()


def test_train_config_from_toml(tmp_path):
    """A TOML file sets fields (architecture as a table); unknown keys are refused."""
    path = tmp_path / "train.toml"
    path.write_text(
        "n_max = 300\nrl_steps = 10\nsizes = [[50, 5], [1000, 10]]\n"
        "[architecture]\nhidden_dim = 32\n"
    )
    config = TrainConfig.from_toml(path)
    assert (config.n_max, config.rl_steps, config.architecture.hidden_dim) == (300, 10, 32)
    assert config.sizes == ((50, 5), (1000, 10))
    assert config.n_min == TrainConfig().n_min
    path.write_text("n_mx = 300\n")
    with pytest.raises(InvalidParameterError, match="n_mx"):
        TrainConfig.from_toml(path)


def test_a_sector_head_run_learns_charges_then_reinforces_depots_and_cuts(tmp_path):
    """Charges of the balanced sweep train the sector head (its loss and cut readout are
    logged); REINFORCE then samples depots and noisy cuts, and moves the sector head too."""
    from service.training.teacher import TeacherSpec, generate_teacher_shards, load_charge_dataset

    spec = TeacherSpec(n_min=10, n_max=30, m_max=3, fleet_weights=(1.0, 0.0, 0.0))
    generate_teacher_shards(tmp_path / "charges", 4, seed=1, spec=spec, kind="charges")
    items = load_charge_dataset(tmp_path / "charges")
    assert len(items) == 4
    assert all(np.isclose(c.mean(), 1.0) and (c > 0).all() for _, c in items)
    config = dataclasses.replace(
        TINY,
        charge_dataset=str(tmp_path / "charges"),
        imitation_steps=2,
        rl_steps=2,
        architecture=PolicyConfig(
            hidden_dim=16, num_layers=2, neighbours=4, rounds=1, start="baseline", sector_head=True
        ),
    )
    trainer = Trainer(config, tmp_path / "run", quiet=True)
    before = {
        k: v.clone() for k, v in trainer.network.state_dict().items() if k.startswith("charge")
    }
    trainer.run(until_step=2)
    records = [json.loads(x) for x in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert all(r["charge_loss"] >= 0 and r["cut_error_sectors"] >= 0 for r in records)
    after_imitation = {k: v.clone() for k, v in trainer.network.state_dict().items() if k in before}
    assert any(not torch.equal(before[k], after_imitation[k]) for k in before)
    trainer.run()
    records = [json.loads(x) for x in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert [r["phase"] for r in records] == ["imitation"] * 2 + ["reinforce"] * 2
    assert all(np.isfinite(r["loss"]) and r["cost"] > 0 for r in records[2:])
    state = trainer.network.state_dict()
    assert any(not torch.equal(after_imitation[k], state[k]) for k in before)
    trainer.close()


def test_the_imitation_learning_rate_decays_on_a_cosine_to_its_end_value():
    """Start value at step 0, the midpoint halfway, the end value at the last imitation step;
    constant without an end value; an end above the start is refused."""
    config = dataclasses.replace(
        TINY, imitation_steps=101, imitation_lr=1e-3, imitation_lr_end=1e-5
    )
    assert config.imitation_lr_at(0) == pytest.approx(1e-3)
    assert config.imitation_lr_at(50) == pytest.approx((1e-3 + 1e-5) / 2)
    assert config.imitation_lr_at(100) == pytest.approx(1e-5)
    assert TINY.imitation_lr_at(2) == TINY.imitation_lr
    with pytest.raises(InvalidParameterError, match="imitation_lr_end"):
        dataclasses.replace(TINY, imitation_lr_end=1.0)


@pytest.mark.parametrize("centred", [True, False])
def test_centred_advantages_ignore_what_all_samples_of_an_instance_share(tmp_path, centred):
    """Every sample of an instance costs the same (twice the greedy baseline): with centred
    advantages nothing is left to learn (loss 0, weights unchanged); with eq. 28's alone the
    common advantage of -1 still moves the weights."""
    config = dataclasses.replace(TINY, centre_advantages=centred, imitation_steps=0)
    trainer = Trainer(config, tmp_path / "run", quiet=True)
    before = _weights_digest(trainer.network)

    def costs(problems, blocks):
        sampled = len(blocks[0]) == config.samples
        return [np.full(len(b), 2.0 if sampled else 1.0) for b in blocks]

    trainer.rewards.costs = costs
    record = trainer.reinforce_step()
    assert record["advantage"] == pytest.approx(-1.0)
    if centred:
        assert record["loss"] == 0.0
        assert _weights_digest(trainer.network) == before
    else:
        assert record["loss"] != 0.0
        assert _weights_digest(trainer.network) != before
    trainer.close()
