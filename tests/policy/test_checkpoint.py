"""Checkpoints: safetensors + card, strict loading, sha256 verified, never unpickled."""

import json

import numpy as np
import pytest
import torch

from service.core import ModelError, instance_set
from service.policy.checkpoint import (
    load_policy,
    random_checkpoint,
    read_card,
    save_checkpoint,
    untrained_like,
)
from service.policy.network import FLEET_INPUT_DIM, PolicyConfig, PolicyNetwork


@pytest.fixture()
def checkpoint(tmp_path):
    random_checkpoint(tmp_path / "ckpt", seed=5)
    return tmp_path / "ckpt"


def test_round_trip_rebuilds_the_same_network_from_its_card(checkpoint):
    """A saved checkpoint loads into an identical network, rebuilt from the card's config."""
    policy = load_policy(checkpoint)
    torch.manual_seed(5)
    reference = PolicyNetwork(PolicyConfig(hidden_dim=16, num_layers=2))
    for key, value in reference.state_dict().items():
        assert torch.equal(policy.network.state_dict()[key], value)
    card = read_card(checkpoint)
    assert policy.sha256 == card["weights_sha256"] and len(policy.sha256) == 64
    assert card["architecture"]["hidden_dim"] == 16 and policy.version == "test-random-5"


def test_tampered_weights_are_refused(checkpoint):
    """One flipped byte in the weights changes the sha256: loading must fail."""
    path = checkpoint / "model.safetensors"
    data = bytearray(path.read_bytes())
    data[-1] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(ModelError, match="sha256"):
        load_policy(checkpoint)


def test_truncated_weights_are_refused(checkpoint):
    """A half-copied weights file is refused before it reaches the network."""
    path = checkpoint / "model.safetensors"
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(ModelError):
        load_policy(checkpoint)


def test_missing_checkpoint_and_unknown_format_are_refused(tmp_path, checkpoint):
    """No card, a card of another format version or an unknown field: clear ModelError."""
    with pytest.raises(ModelError, match="no model card"):
        load_policy(tmp_path / "nowhere")
    card = json.loads((checkpoint / "card.json").read_text())
    (checkpoint / "card.json").write_text(json.dumps({**card, "format_version": 99}))
    with pytest.raises(ModelError, match="format_version"):
        load_policy(checkpoint)
    card["architecture"]["dropout"] = 0.1
    (checkpoint / "card.json").write_text(json.dumps(card))
    with pytest.raises(ModelError, match="unknown architecture"):
        load_policy(checkpoint)


def test_card_whose_architecture_disagrees_with_the_weights_is_refused(tmp_path):
    """A card that claims another width than the stored tensors cannot be loaded."""
    network = PolicyNetwork(PolicyConfig(hidden_dim=16, num_layers=2))
    save_checkpoint(tmp_path, network, {"version": "v"})
    card = json.loads((tmp_path / "card.json").read_text())
    card["architecture"]["hidden_dim"] = 32
    (tmp_path / "card.json").write_text(json.dumps(card))
    with pytest.raises(ModelError, match="do not match"):
        load_policy(tmp_path)


def test_weights_file_holds_no_pickle(checkpoint):
    """The weights are safetensors (JSON header + raw tensors), not a pickle stream."""
    data = (checkpoint / "model.safetensors").read_bytes()
    header_length = int.from_bytes(data[:8], "little")
    header = json.loads(data[8 : 8 + header_length])
    assert "project.0.weight" in header
    assert not data.startswith(b"\x80")  # pickle protocol marker


def test_untrained_like_keeps_architecture_but_not_weights(checkpoint):
    """The benchmark's untrained row: same config, fresh seeded weights, distinct answers."""
    policy = load_policy(checkpoint)
    untrained = untrained_like(policy, seed=1)
    assert untrained.network.config == policy.network.config
    assert untrained.name == "gnpn-untrained"
    problem = instance_set(30, 4, 1, 3)[0]
    a = untrained.log_probs(problem)
    b = policy.log_probs(problem)
    assert not np.allclose(a.numpy(), b.numpy())


def _coordinates_only_checkpoint(directory, **architecture) -> dict:
    """A checkpoint of a network without fleet inputs, its card rewritten as format 2 wrote
    it (no ``fleet_inputs`` field)."""
    torch.manual_seed(7)
    config = PolicyConfig(
        hidden_dim=16, num_layers=2, input_dim=3, fleet_inputs=False, **architecture
    )
    save_checkpoint(directory, PolicyNetwork(config), {"version": "old"})
    card = json.loads((directory / "card.json").read_text())
    del card["architecture"]["fleet_inputs"]
    card["format_version"] = 2
    (directory / "card.json").write_text(json.dumps(card))
    return card


def test_a_format_1_card_loads_as_the_papers_decoder_and_cannot_name_rounds(tmp_path):
    """Version 1 predates the equity rounds: it loads with rounds = 0 (same weights), and a
    version 1 card that names rounds is refused rather than guessed at."""
    checkpoint = tmp_path / "old"
    card = _coordinates_only_checkpoint(checkpoint)
    assert card["architecture"]["rounds"] == 0
    legacy = {
        k: v for k, v in card["architecture"].items() if k not in ("rounds", "start", "sector_head")
    }
    (checkpoint / "card.json").write_text(
        json.dumps({**card, "format_version": 1, "architecture": legacy})
    )
    policy = load_policy(checkpoint)
    assert policy.network.config.rounds == 0 and policy.network.config.start == "decoder"
    assert policy.network.equity is None
    with_rounds = {**legacy, "rounds": 0}
    (checkpoint / "card.json").write_text(
        json.dumps({**card, "format_version": 1, "architecture": with_rounds})
    )
    with pytest.raises(ModelError, match="cannot name 'rounds'"):
        load_policy(checkpoint)


def test_a_new_checkpoint_is_format_4_with_fleet_inputs(checkpoint):
    """What this build writes: format 4, the fleet inputs named and sized in the card."""
    card = read_card(checkpoint)
    assert card["format_version"] == 4
    assert card["architecture"]["fleet_inputs"] is True
    assert card["architecture"]["input_dim"] == FLEET_INPUT_DIM


def _plain_and_fleet():
    """A paper's problem and the same map with open tours, speeds and service times."""
    from service.core import Constraints, Problem

    plain = instance_set(40, 4, 1, 9)[0]
    rng = np.random.default_rng(1)
    fleet = Problem(
        plain.depots,
        plain.tasks,
        open_tour=np.array([True, False, True, False]),
        constraints=Constraints(4, 40, speed=rng.uniform(0.5, 2, 4), service_time=rng.random(40)),
    )
    return plain, fleet


def test_a_format_2_checkpoint_is_migrated_and_decodes_as_before(tmp_path):
    """A coordinates-only (format 2) checkpoint loads as a fleet-input network whose new
    weights are zero: on the paper's problem and on a fleet problem (speeds, open tours,
    service times) its log-probabilities and charges equal the old network's exactly."""
    from service.core.normalize import normalize
    from service.policy.features import build_batch

    checkpoint = tmp_path / "old"
    _coordinates_only_checkpoint(checkpoint, rounds=1, start="baseline", sector_head=True)
    policy = load_policy(checkpoint)
    assert policy.card["migrated_from_format"] == 2 and policy.card["format_version"] == 4
    assert policy.network.config.fleet_inputs
    torch.manual_seed(7)
    old = PolicyNetwork(
        PolicyConfig(
            hidden_dim=16,
            num_layers=2,
            input_dim=3,
            fleet_inputs=False,
            rounds=1,
            start="baseline",
            sector_head=True,
        )
    ).eval()
    plain, fleet = _plain_and_fleet()
    for problem in (plain, fleet):
        graph = normalize(problem)
        with torch.inference_mode():
            before = old(build_batch([graph], 10), 1)
            after = policy.network(build_batch([graph], 10, [problem], True), 1)
        assert torch.equal(before.log_probs, after.log_probs)
        assert torch.equal(before.log_charge, after.log_charge)


def test_old_cards_that_claim_fleet_inputs_or_another_width_are_refused(tmp_path):
    """A format 2 card naming fleet_inputs, or with an input_dim other than 3, is refused."""
    checkpoint = tmp_path / "old"
    card = _coordinates_only_checkpoint(checkpoint)
    (checkpoint / "card.json").write_text(
        json.dumps({**card, "architecture": {**card["architecture"], "fleet_inputs": True}})
    )
    with pytest.raises(ModelError, match="cannot name 'fleet_inputs'"):
        load_policy(checkpoint)
    (checkpoint / "card.json").write_text(
        json.dumps({**card, "architecture": {**card["architecture"], "input_dim": 27}})
    )
    with pytest.raises(ModelError, match="input_dim"):
        load_policy(checkpoint)


def test_a_format_3_card_whose_input_width_disagrees_with_fleet_inputs_is_refused(checkpoint):
    """fleet_inputs fixes input_dim: a card claiming the paper's 3 inputs with fleet inputs
    is refused before any weight is read."""
    card = json.loads((checkpoint / "card.json").read_text())
    card["architecture"]["input_dim"] = 3
    (checkpoint / "card.json").write_text(json.dumps(card))
    with pytest.raises(ModelError, match="input_dim must be"):
        load_policy(checkpoint)


def _format_3_checkpoint(directory, seed: int = 11, **architecture):
    """A checkpoint as format 3 wrote it: fleet inputs without loads (27 inputs), random
    weights on every column, its zero slots included."""
    from dataclasses import replace

    from service.policy.checkpoint import FORMAT_3_INPUT_DIM

    torch.manual_seed(seed)
    config = replace(
        PolicyConfig(hidden_dim=16, num_layers=2, **architecture), input_dim=FORMAT_3_INPUT_DIM
    )
    network = PolicyNetwork(config)
    with torch.no_grad():
        network.leg_weight.copy_(torch.tensor([0.3, -0.2]))
    save_checkpoint(directory, network, {"version": "format-3"})
    card = json.loads((directory / "card.json").read_text())
    card["format_version"] = 3
    (directory / "card.json").write_text(json.dumps(card))
    return network.eval()


def _format_3_columns(problem, graph):
    """The fleet columns format 3 fed its network: this build's, moved to the old layout,
    zero in the old slots."""
    from service.policy.fleet import FORMAT_3_LAYOUT, FORMAT_3_SLOTS, NODE_LAYOUT, node_columns

    columns = node_columns(problem, graph)
    place = {name: k for k, name in enumerate(NODE_LAYOUT)}
    old = np.zeros((columns.shape[0], len(FORMAT_3_LAYOUT)), dtype=np.float32)
    for k, name in enumerate(FORMAT_3_LAYOUT):
        if name not in FORMAT_3_SLOTS:
            old[:, k] = columns[:, place[name]]
    return old


def test_a_format_3_checkpoint_is_migrated_and_decodes_as_before(tmp_path):
    """A format 3 network (fleet inputs, no loads) loads as format 4 with zero weights on the
    load and pairing columns: on a fleet problem its log-probabilities and charges equal the
    old network's fed the old layout, and on a shipment problem the new columns change
    nothing either."""
    from service.core.generators import random_shipments
    from service.core.normalize import normalize
    from service.policy.features import build_batch

    checkpoint = tmp_path / "v3"
    old = _format_3_checkpoint(checkpoint, rounds=1, start="baseline", sector_head=True)
    policy = load_policy(checkpoint)
    assert policy.card["migrated_from_format"] == 3 and policy.card["format_version"] == 4
    assert policy.card["architecture"]["input_dim"] == FLEET_INPUT_DIM
    assert not policy.reads_loads
    plain, fleet = _plain_and_fleet()
    loaded = random_shipments(np.random.default_rng(2), 20, 4, 3.0)
    for problem in (plain, fleet, loaded):
        graph = normalize(problem)
        batch = build_batch([graph], 10, [problem], True)
        old_batch = build_batch([graph], 10, [problem], True)
        paper = old_batch.features[:, :3]
        old_columns = torch.from_numpy(_format_3_columns(problem, graph))
        old_batch.features = torch.cat([paper, old_columns], dim=1)
        with torch.inference_mode():
            before = old(old_batch, 1)
            after = policy.network(batch, 1)
        assert torch.equal(before.log_probs, after.log_probs)
        assert torch.equal(before.log_charge, after.log_charge)


def test_a_format_3_card_of_another_width_is_refused(tmp_path):
    """A format 3 card must have format 3's width and name fleet inputs."""
    checkpoint = tmp_path / "v3"
    _format_3_checkpoint(checkpoint)
    card = json.loads((checkpoint / "card.json").read_text())
    (checkpoint / "card.json").write_text(
        json.dumps({**card, "architecture": {**card["architecture"], "input_dim": 35}})
    )
    with pytest.raises(ModelError, match="input_dim 27"):
        load_policy(checkpoint)
    (checkpoint / "card.json").write_text(
        json.dumps({**card, "architecture": {**card["architecture"], "fleet_inputs": False}})
    )
    with pytest.raises(ModelError, match="fleet_inputs"):
        load_policy(checkpoint)
