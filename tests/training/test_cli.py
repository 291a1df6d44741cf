"""``gnpn train``: a resumed run takes changed fields from a TOML file, never its architecture."""

import json

import pytest

from service.cli import main

TINY_TOML = """
n_min = 8
n_max = 16
m_min = 2
m_max = 3
imitation_steps = 1
imitation_batch_size = 2
rl_steps = 0
eval_every = 50
eval_instances = 4
reward_workers = 0

[architecture]
hidden_dim = 8
num_layers = 1
neighbours = 4
"""


def _state_config(run_dir):
    return json.loads((run_dir / "state.json").read_text())["config"]


def test_a_resumed_run_takes_the_fields_of_its_config_file_and_flags_win(tmp_path):
    """Resuming with a file that sets fleet_weights, n_max and charge_noise_modes changes them
    (flag --n-max beats the file's); the steps go on from where the run stopped."""
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    run = tmp_path / "run"
    assert (
        main(["train", "--run-dir", str(run), "--config", str(tmp_path / "tiny.toml"), "--quiet"])
        == 0
    )
    assert _state_config(run)["fleet_weights"] == [0.5, 0.25, 0.25]
    (tmp_path / "change.toml").write_text(
        "fleet_weights = [1.0, 0.0, 0.0]\nn_max = 30\ncharge_noise_modes = 4\nimitation_steps = 2\n"
    )
    args = ["train", "--run-dir", str(run), "--resume", "--quiet"]
    assert main([*args, "--config", str(tmp_path / "change.toml"), "--n-max", "20"]) == 0
    config = _state_config(run)
    assert config["fleet_weights"] == [1.0, 0.0, 0.0]
    assert (config["n_max"], config["charge_noise_modes"], config["imitation_steps"]) == (20, 4, 2)
    assert json.loads((run / "state.json").read_text())["step"] == 2


def test_a_resumed_run_refuses_a_new_architecture_or_unknown_fields(tmp_path):
    """The weights fix the architecture, and a typo is not silently ignored."""
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    run = tmp_path / "run"
    assert (
        main(["train", "--run-dir", str(run), "--config", str(tmp_path / "tiny.toml"), "--quiet"])
        == 0
    )
    (tmp_path / "arch.toml").write_text("[architecture]\nhidden_dim = 16\n")
    with pytest.raises(SystemExit, match="architecture"):
        main(["train", "--run-dir", str(run), "--resume", "--config", str(tmp_path / "arch.toml")])
    (tmp_path / "typo.toml").write_text("n_mx = 30\n")
    with pytest.raises(SystemExit, match="n_mx"):
        main(["train", "--run-dir", str(run), "--resume", "--config", str(tmp_path / "typo.toml")])


def test_the_cards_evaluation_scores_the_served_decoder(monkeypatch):
    """The card's evaluation table routes what ``GnpnPolicy.propose`` serves (the arbiter
    included) and the baseline allocator, on the listed groups: the shipped model's numbers
    recomputed by hand."""
    import numpy as np

    import service.training.cli as cli
    from service.core.generators import instance_set
    from service.factory import build_allocator
    from service.heuristics.allocators import default_allocation
    from service.routing.lkh import LKHSolver
    from service.routing.protocol import route_assignment

    monkeypatch.setattr(cli, "CARD_EVALUATION_GROUPS", (("single", 30, 3),))
    monkeypatch.setattr(cli, "CARD_EVALUATION_COUNT", 3)
    policy = build_allocator("gnpn")
    table = cli.evaluation_table(policy.network)
    problems = instance_set(30, 3, 3, cli.CARD_EVALUATION_SEED, "single")
    solver = LKHSolver()
    served = np.mean(
        [route_assignment(p, policy.propose(p, 0, 0)[0], solver).makespan(p) for p in problems]
    )
    baseline = np.mean(
        [route_assignment(p, default_allocation(p), solver).makespan(p) for p in problems]
    )
    row = table["single n=30 m=3"]
    assert row["instances"] == 3 and row["seed"] == cli.CARD_EVALUATION_SEED
    assert row["gnpn_greedy_max_tour"] == pytest.approx(served, abs=1e-4)
    assert row["baseline_allocator_max_tour"] == pytest.approx(baseline, abs=1e-4)


def test_export_current_writes_the_runs_current_model(tmp_path, monkeypatch):
    """``--export-current`` exports the run's latest weights (those of its state), whatever
    the REINFORCE baseline scores on the evaluation set."""
    import hashlib

    import service.training.cli as cli
    from service.policy.checkpoint import load_policy
    from service.training.run_state import load_run_network

    monkeypatch.setattr(cli, "CARD_EVALUATION_GROUPS", (("single", 12, 2),))
    monkeypatch.setattr(cli, "CARD_EVALUATION_COUNT", 2)
    (tmp_path / "tiny.toml").write_text(TINY_TOML.replace("rl_steps = 0", "rl_steps = 3"))
    run = tmp_path / "run"
    args = ["train", "--run-dir", str(run), "--config", str(tmp_path / "tiny.toml"), "--quiet"]
    assert main(args) == 0
    out = tmp_path / "exported"
    flags = ["--resume", "--export", str(out), "--export-only", "--export-current"]
    assert main(["train", "--run-dir", str(run), "--quiet", *flags]) == 0

    def digest(network):
        state = network.state_dict()
        return hashlib.sha256(b"".join(state[k].numpy().tobytes() for k in sorted(state)))

    exported = load_policy(out).network
    assert digest(exported).hexdigest() == digest(load_run_network(run)).hexdigest()
    card = json.loads((out / "card.json").read_text())
    assert card["training"]["steps"] == 4 and "single n=12 m=2" in card["evaluation"]


def _tiny_run(tmp_path, monkeypatch):
    """A finished tiny run in ``tmp_path / "run"``, with a two-instance card evaluation."""
    import service.training.cli as cli

    monkeypatch.setattr(cli, "CARD_EVALUATION_GROUPS", (("single", 12, 2),))
    monkeypatch.setattr(cli, "CARD_EVALUATION_COUNT", 2)
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    run = tmp_path / "run"
    args = ["train", "--run-dir", str(run), "--config", str(tmp_path / "tiny.toml"), "--quiet"]
    assert main(args) == 0
    return run


def test_an_export_only_resume_reads_no_dataset(tmp_path, monkeypatch):
    """A run resumed only to export its model does not open its teacher dataset: a path that
    does not exist on this machine (the data stayed where the run trained) still exports."""
    run = _tiny_run(tmp_path, monkeypatch)
    missing = tmp_path / "not-here"
    out = tmp_path / "exported"
    flags = ["--resume", "--teacher-dataset", str(missing), "--export", str(out), "--export-only"]
    assert main(["train", "--run-dir", str(run), "--quiet", *flags]) == 0
    card = json.loads((out / "card.json").read_text())
    assert card["training"]["config"]["teacher_dataset"] == str(missing)
    assert "single n=12 m=2" in card["evaluation"] and not missing.exists()


def test_the_card_names_the_machine_the_run_trained_on_not_the_exporting_one(tmp_path, monkeypatch):
    """The run state records where its steps ran; an export-only resume on another machine
    writes the training machine into the card, not the exporting one."""
    import service.training.run_state as run_state

    run = _tiny_run(tmp_path, monkeypatch)
    trained_on = json.loads((run / "state.json").read_text())["hardware"]
    assert trained_on["processor"] == run_state.cpu_model()
    monkeypatch.setattr(run_state, "cpu_model", lambda: "Exporting Machine 9000")
    out = tmp_path / "exported"
    flags = ["--resume", "--export", str(out), "--export-only"]
    assert main(["train", "--run-dir", str(run), "--quiet", *flags]) == 0
    card = json.loads((out / "card.json").read_text())
    assert card["training"]["hardware"] == trained_on
