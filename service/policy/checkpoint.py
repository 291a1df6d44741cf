"""Checkpoints: safetensors weights + a JSON model card; loading never unpickles anything.

A checkpoint is a directory (format 4: the architecture names ``fleet_inputs``, whose columns
include the loads and the pickup-delivery pairing; formats 1 and 2, coordinates only, and 3,
the fleet without loads, are migrated on loading, see MIGRATED_FORMAT_VERSIONS):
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
from dataclasses import replace
from pathlib import Path

import safetensors.torch
import torch
from safetensors.torch import load as load_safetensors_bytes  # no pickle: raw tensors

from ..core.errors import ModelError
from .decoding import ARBITER_PHASES
from .fleet import FORMAT_3_LAYOUT, FORMAT_3_SLOTS, NODE_LAYOUT
from .network import FLEET_INPUT_DIM, PAPER_INPUT_DIM, PolicyConfig, PolicyNetwork
from .policy import GnpnPolicy

CHECKPOINT_FORMAT = "gnpn-checkpoint"
CHECKPOINT_FORMAT_VERSION = 4
#: Versions this build reads. Version 1 predates the equity rounds: its architecture has no
#: ``rounds``, ``start`` or ``sector_head`` field and means the paper's decoder alone.
VERSION_1_DEFAULTS = {"rounds": 0, "start": "decoder", "sector_head": False}
#: Versions 1 and 2 read coordinates only: no ``fleet_inputs`` field, ``input_dim`` 3. They
#: are migrated on loading to a network with fleet inputs whose weights on every new input
#: are zero (the projection's new columns, the leg weights), which computes exactly what the
#: old network did (``migrate_state``); the card then says ``migrated_from_format``.
#: Version 3 read the fleet without loads (``fleet.FORMAT_3_LAYOUT``, input_dim 27): its
#: columns move to their place in ``fleet.NODE_LAYOUT``, its zero slots are dropped and every
#: load and pairing column gets zero weights, which again computes what it did.
MIGRATED_FORMAT_VERSIONS = (1, 2, 3)
READABLE_FORMAT_VERSIONS = (1, 2, 3, 4)
#: The input width of a format 3 network: the paper's three and ``fleet.FORMAT_3_LAYOUT``.
FORMAT_3_INPUT_DIM = PAPER_INPUT_DIM + len(FORMAT_3_LAYOUT)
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
    if not isinstance(architecture, dict):
        raise ModelError("the card's architecture must be an object")
    version = card["format_version"]
    if version == 1:
        for name in VERSION_1_DEFAULTS:
            if name in architecture:
                raise ModelError(f"a format_version 1 card cannot name {name!r}")
        architecture = {**architecture, **VERSION_1_DEFAULTS}
    migrated = version in MIGRATED_FORMAT_VERSIONS
    old_layout: tuple[str, ...] = ()
    if version == 3:
        if architecture.get("fleet_inputs") is not True:
            raise ModelError("a format_version 3 card must name 'fleet_inputs': true")
        if architecture.get("input_dim") != FORMAT_3_INPUT_DIM:
            raise ModelError(
                f"a format_version 3 card has input_dim {FORMAT_3_INPUT_DIM}, "
                f"not {architecture.get('input_dim')!r}"
            )
        old_layout = FORMAT_3_LAYOUT
        architecture = {**architecture, "input_dim": FLEET_INPUT_DIM}
        old_config = replace(PolicyConfig.from_dict(architecture), input_dim=FORMAT_3_INPUT_DIM)
    elif migrated:
        if "fleet_inputs" in architecture:
            raise ModelError(f"a format_version {version} card cannot name 'fleet_inputs'")
        if architecture.get("input_dim") != PAPER_INPUT_DIM:
            raise ModelError(
                f"a format_version {version} card has input_dim {PAPER_INPUT_DIM}, "
                f"not {architecture.get('input_dim')!r}"
            )
        old_config = PolicyConfig.from_dict({**architecture, "fleet_inputs": False})
        architecture = {**architecture, "fleet_inputs": True, "input_dim": FLEET_INPUT_DIM}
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
        if migrated:
            old_network = PolicyNetwork(old_config)
            old_network.load_state_dict(state, strict=True)
            state = migrate_state(old_network.state_dict(), network, old_layout)
        network.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise ModelError(f"weights do not match the card's architecture: {exc}") from exc
    network.eval()
    loaded = {**card, "weights_sha256": digest}
    if migrated:
        loaded.update(
            format_version=CHECKPOINT_FORMAT_VERSION,
            migrated_from_format=version,
            architecture=config.to_dict(),
        )
    return network, loaded


def widened_projection(weight: torch.Tensor, old_layout: tuple[str, ...]) -> torch.Tensor:
    """An input projection's weight (or a tensor shaped like it, e.g. Adam's moments) over
    this build's inputs: the paper's three columns as they were, each fleet column of
    ``old_layout`` (() for a coordinates-only network) at its place in ``fleet.NODE_LAYOUT``,
    zero for every column the old network did not read (its zero slots are dropped)."""
    if weight.ndim != 2 or weight.shape[1] != PAPER_INPUT_DIM + len(old_layout):
        raise ModelError("the old input projection has an unexpected shape")
    wide = torch.zeros((weight.shape[0], FLEET_INPUT_DIM), dtype=weight.dtype)
    wide[:, :PAPER_INPUT_DIM] = weight[:, :PAPER_INPUT_DIM]
    place = {name: PAPER_INPUT_DIM + k for k, name in enumerate(NODE_LAYOUT)}
    for k, name in enumerate(old_layout):
        if name not in FORMAT_3_SLOTS:
            wide[:, place[name]] = weight[:, PAPER_INPUT_DIM + k]
    return wide


def migrate_state(
    old: dict[str, torch.Tensor], network: PolicyNetwork, old_layout: tuple[str, ...] = ()
) -> dict[str, torch.Tensor]:
    """An older network's weights as this build's: the input projection is widened
    (``widened_projection``: zero weights on every input the old one did not read) and a
    coordinates-only network gets zero leg weights, so on every input the migrated network
    computes what the old one did (tests pin this down)."""
    state = {k: v.clone() for k, v in old.items()}
    target = network.state_dict()
    wide = widened_projection(state["project.0.weight"], old_layout)
    if wide.shape != target["project.0.weight"].shape:
        raise ModelError("the old input projection has an unexpected shape")
    state["project.0.weight"] = wide
    if "leg_weight" not in state:
        state["leg_weight"] = torch.zeros_like(target["leg_weight"])
    return state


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
    "migrate_state",
    "random_checkpoint",
    "read_card",
    "save_checkpoint",
    "untrained_like",
]
