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
from service.policy.network import PolicyConfig, PolicyNetwork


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


def test_a_format_1_card_loads_as_the_papers_decoder_and_cannot_name_rounds(checkpoint):
    """Version 1 predates the equity rounds: it loads with rounds = 0 (same weights), and a
    version 1 card that names rounds is refused rather than guessed at."""
    card = json.loads((checkpoint / "card.json").read_text())
    assert card["format_version"] == 2 and card["architecture"]["rounds"] == 0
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
