"""Checkpoints: safetensors weights + a JSON model card; loading never unpickles anything.

A checkpoint is a directory:
    card.json          format, format_version, name, version, architecture (PolicyConfig),
                       training config and seed, steps, wall time, hardware, evaluation table,
                       weights_sha256
    model.safetensors  the network's state dict

Loading is strict: the card must be of a known format, the architecture must rebuild the
network exactly (no unknown or missing fields), the weights' sha256 must match the card, and
the state dict must match the network key for key and shape for shape.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import safetensors.torch
import torch
from safetensors.torch import load as load_safetensors_bytes  # no pickle: raw tensors

from ..core.errors import ModelError
from .decoding import ARBITER_PHASES
from .network import PolicyConfig, PolicyNetwork
from .policy import GnpnPolicy

CHECKPOINT_FORMAT = "gnpn-checkpoint"
CHECKPOINT_FORMAT_VERSION = 2
#: Versions this build reads. Version 1 predates the equity rounds: its architecture has no
#: ``rounds``, ``start`` or ``sector_head`` field and means the paper's decoder alone.
VERSION_1_DEFAULTS = {"rounds": 0, "start": "decoder", "sector_head": False}
READABLE_FORMAT_VERSIONS = (1, 2)
CARD_FILE = "card.json"
WEIGHTS_FILE = "model.safetensors"


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _write_atomically(path: Path, data: bytes) -> None:
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_bytes(data)
    os.replace(temporary, path)


def save_checkpoint(directory: str | Path, network: PolicyNetwork, card: dict) -> dict:
    """Write weights then card (the card last, so a half-written checkpoint never loads)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().contiguous().clone() for k, v in network.state_dict().items()}
    data = safetensors.torch.save(state, metadata={"format": CHECKPOINT_FORMAT})
    full_card = {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_FORMAT_VERSION,
        "name": "gnpn",
        **card,
        "architecture": network.config.to_dict(),
        "weights_file": WEIGHTS_FILE,
        "weights_sha256": sha256_hex(data),
    }
    _write_atomically(directory / WEIGHTS_FILE, data)
    _write_atomically(directory / CARD_FILE, (json.dumps(full_card, indent=2) + "\n").encode())
    return full_card


def read_card(directory: str | Path) -> dict:
    path = Path(directory) / CARD_FILE
    try:
        card = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise ModelError(f"no model card at {path}") from exc
    except (OSError, ValueError) as exc:
        raise ModelError(f"unreadable model card {path}: {exc}") from exc
    if not isinstance(card, dict) or card.get("format") != CHECKPOINT_FORMAT:
        raise ModelError(f"{path} is not a {CHECKPOINT_FORMAT} card")
    if card.get("format_version") not in READABLE_FORMAT_VERSIONS:
        raise ModelError(
            f"checkpoint format_version {card.get('format_version')!r} is not supported "
            f"(this build reads {', '.join(map(str, READABLE_FORMAT_VERSIONS))})"
        )
    for key in ("architecture", "weights_sha256", "version"):
        if key not in card:
            raise ModelError(f"model card {path} lacks {key!r}")
    return card


def load_network(directory: str | Path) -> tuple[PolicyNetwork, dict]:
    directory = Path(directory)
    card = read_card(directory)
    architecture = card["architecture"]
    if card["format_version"] == 1 and isinstance(architecture, dict):
        for name in VERSION_1_DEFAULTS:
            if name in architecture:
                raise ModelError(f"a format_version 1 card cannot name {name!r}")
        architecture = {**architecture, **VERSION_1_DEFAULTS}
    config = PolicyConfig.from_dict(architecture)
    weights_path = directory / card.get("weights_file", WEIGHTS_FILE)
    if weights_path.parent != directory:
        raise ModelError("weights_file must name a file inside the checkpoint directory")
    try:
        data = weights_path.read_bytes()
    except OSError as exc:
        raise ModelError(f"cannot read weights {weights_path}: {exc}") from exc
    digest = sha256_hex(data)
    if digest != card["weights_sha256"]:
        raise ModelError(
            f"sha256 of {weights_path.name} is {digest}, the card says {card['weights_sha256']}: "
            "refusing a truncated or tampered checkpoint"
        )
    try:
        state = load_safetensors_bytes(data)
    except Exception as exc:  # safetensors raises its own error types
        raise ModelError(f"malformed safetensors file {weights_path}: {exc}") from exc
    network = PolicyNetwork(config)
    try:
        network.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise ModelError(f"weights do not match the card's architecture: {exc}") from exc
    network.eval()
    return network, {**card, "weights_sha256": digest}


def load_policy(
    directory: str | Path,
    threads: int | None = None,
    arbiter: bool = True,
    arbiter_phases: int = ARBITER_PHASES,
) -> GnpnPolicy:
    network, card = load_network(directory)
    return GnpnPolicy(
        network, card, threads=threads, arbiter=arbiter, arbiter_phases=arbiter_phases
    )


def untrained_like(policy: GnpnPolicy, seed: int = 0) -> GnpnPolicy:
    """The same architecture with fresh random weights: the benchmark's 'what training bought'."""
    torch.manual_seed(seed)
    network = PolicyNetwork(policy.network.config).eval()
    state = safetensors.torch.save({k: v.contiguous() for k, v in network.state_dict().items()})
    card = {
        "name": "gnpn-untrained",
        "version": f"untrained-seed{seed}",
        "architecture": network.config.to_dict(),
        "weights_sha256": sha256_hex(state),
    }
    return GnpnPolicy(network, card, threads=None, name="gnpn-untrained")


def random_checkpoint(directory: str | Path, config: PolicyConfig | None = None, seed: int = 0):
    """A small random-weight checkpoint for tests (never shipped)."""
    torch.manual_seed(seed)
    network = PolicyNetwork(config or PolicyConfig(hidden_dim=16, num_layers=2))
    return save_checkpoint(
        directory, network, {"version": f"test-random-{seed}", "training": {"steps": 0}}
    )


__all__ = [
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_FORMAT_VERSION",
    "GnpnPolicy",
    "load_network",
    "load_policy",
    "random_checkpoint",
    "read_card",
    "save_checkpoint",
    "untrained_like",
]
