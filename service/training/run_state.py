"""A training run on disk: resumable state (safetensors + JSON) and the exported checkpoint.

``state.safetensors`` holds the model, the REINFORCE baseline, Adam's moments and the torch
sampler's RNG state; ``state.json`` the config, step, wall time, baseline bookkeeping, Adam's
parameter groups and the numpy RNG state. Both are replaced atomically, so a run killed while
saving resumes from the previous save. Nothing is pickled.
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import safetensors.torch
import torch

from ..hardware import cpu_model
from ..policy.checkpoint import FORMAT_3_INPUT_DIM, save_checkpoint, widened_projection
from ..policy.fleet import FORMAT_3_LAYOUT
from ..policy.network import FLEET_INPUT_DIM, PolicyConfig, PolicyNetwork
from .config import TrainConfig

if TYPE_CHECKING:  # the trainer imports this module
    from .trainer import Trainer

STATE_TENSORS = "state.safetensors"
STATE_META = "state.json"


def current_hardware() -> dict[str, Any]:
    """This machine, as a card or a run state records it."""
    return {
        "machine": platform.machine(),
        "processor": cpu_model(),
        "cpu_count": os.cpu_count(),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
    }


def save_run_state(trainer: Trainer) -> None:
    """Resumable state: weights, baseline, optimizer and RNGs (safetensors + JSON)."""
    baseline = trainer.baseline
    tensors = {f"model.{k}": v for k, v in trainer.network.state_dict().items()}
    tensors.update({f"baseline.{k}": v for k, v in baseline.network.state_dict().items()})
    optimizer_state = trainer.optimizer.state_dict()
    for index, slots in optimizer_state["state"].items():
        for key, value in slots.items():
            tensors[f"optimizer.{index}.{key}"] = value
    tensors["rng.torch_sampler"] = trainer.sampler.get_state()
    tensors = {k: v.detach().contiguous().clone() for k, v in tensors.items()}
    meta = {
        "config": trainer.config.to_dict(),
        "step": trainer.step,
        "wall_time_s": trainer.wall_time,
        "baseline_replacements": baseline.replacements,
        "optimizer_param_groups": optimizer_state["param_groups"],
        "numpy_rng": trainer.rng.bit_generator.state,
        "baseline_eval": None if baseline.costs is None else baseline.costs.tolist(),
        # The machine the steps up to this save ran on (a save follows steps of this process).
        "hardware": trainer.training_hardware or current_hardware(),
        # the checkpoint the run's weights started from (``--init-from``), with its training
        "started_from": trainer.started_from,
    }
    run_dir = trainer.run_dir
    state_path = run_dir / STATE_TENSORS
    safetensors.torch.save_file(tensors, str(state_path) + ".tmp")
    os.replace(str(state_path) + ".tmp", state_path)
    (run_dir / (STATE_META + ".tmp")).write_text(json.dumps(meta, indent=1))
    os.replace(run_dir / (STATE_META + ".tmp"), run_dir / STATE_META)


def read_run_config(run_dir: str | Path) -> dict[str, Any]:
    """The config a run was started with (to rebuild its trainer before loading the state)."""
    meta = json.loads((Path(run_dir) / STATE_META).read_text())
    return upgraded_config(meta["config"])


def upgraded_config(config: dict[str, Any]) -> dict[str, Any]:
    """A stored run config in this build's terms: a run from before fleet inputs read
    coordinates only (its architecture has no ``fleet_inputs``; it resumes as it was); a run
    from before the load inputs (checkpoint format 3's width) resumes at this build's width,
    its weights widened on loading (``upgraded_tensors``)."""
    architecture = config.get("architecture")
    if isinstance(architecture, dict) and "fleet_inputs" not in architecture:
        config = {**config, "architecture": {**architecture, "fleet_inputs": False}}
    elif isinstance(architecture, dict) and architecture.get("input_dim") == FORMAT_3_INPUT_DIM:
        config = {**config, "architecture": {**architecture, "input_dim": FLEET_INPUT_DIM}}
    return config


def upgraded_tensors(tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """A run state saved at checkpoint format 3's input width in this build's layout: the
    model's and the baseline's input projections, and Adam's moments of that projection (the
    only tensors of its shape), widened as ``checkpoint.widened_projection`` does: zero on the
    load and pairing columns, so the resumed run computes what it did."""
    projection = tensors.get("model.project.0.weight")
    if projection is None or projection.shape[1] != FORMAT_3_INPUT_DIM:
        return tensors
    old_shape = projection.shape
    return {
        key: (
            widened_projection(value, FORMAT_3_LAYOUT)
            if value.shape == old_shape and not key.startswith("rng.")
            else value
        )
        for key, value in tensors.items()
    }


def _prefixed(tensors: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    return {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}


def load_run_network(run_dir: str | Path) -> PolicyNetwork:
    """A run's current model alone (for a look at a run in progress), in eval mode."""
    architecture = read_run_config(run_dir)["architecture"]
    network = PolicyNetwork(PolicyConfig.from_dict(architecture))
    tensors = upgraded_tensors(safetensors.torch.load_file(str(Path(run_dir) / STATE_TENSORS)))
    network.load_state_dict(_prefixed(tensors, "model."), strict=True)
    return network.eval()


def load_run_state(trainer: Trainer) -> None:
    """Restore everything ``save_run_state`` wrote into a trainer built from the same config."""
    run_dir = trainer.run_dir
    meta = json.loads((run_dir / STATE_META).read_text())
    tensors = upgraded_tensors(safetensors.torch.load_file(str(run_dir / STATE_TENSORS)))
    trainer.network.load_state_dict(_prefixed(tensors, "model."), strict=True)
    baseline = trainer.baseline
    baseline.network.load_state_dict(_prefixed(tensors, "baseline."), strict=True)
    slots: dict[int, dict[str, torch.Tensor]] = {}
    for key, value in tensors.items():
        if key.startswith("optimizer."):
            _, index, name = key.split(".", 2)
            slots.setdefault(int(index), {})[name] = value
    trainer.optimizer.load_state_dict(
        {"state": slots, "param_groups": meta["optimizer_param_groups"]}
    )
    trainer.sampler.set_state(tensors["rng.torch_sampler"])
    trainer.rng.bit_generator.state = meta["numpy_rng"]
    trainer.step = meta["step"]
    trainer.wall_time = meta["wall_time_s"]
    # States saved before the field existed do not say where they trained.
    trainer.training_hardware = meta.get("hardware")
    trainer.started_from = meta.get("started_from")
    baseline.replacements = meta["baseline_replacements"]
    # The cached costs are the baseline's on the evaluation set the run was saved with; a
    # resumed run that draws another set (other sizes, fleets or seed) must evaluate it afresh,
    # or the paired t-test would pair costs of different instances.
    saved = TrainConfig.from_dict(upgraded_config(meta["config"]))
    if meta["baseline_eval"] is not None and (
        saved.evaluation_key() == trainer.config.evaluation_key()
    ):
        baseline.costs = np.array(meta["baseline_eval"])


def lineage(card: dict[str, Any]) -> dict[str, Any]:
    """What a card says of its checkpoint and its training, for the card of a run started
    from it: name, version, weights, steps, hours, machine, and its own lineage."""
    training = card.get("training", {})
    return {
        "name": card.get("name"),
        "version": card.get("version"),
        "format_version": card.get("format_version"),
        "weights_sha256": card.get("weights_sha256"),
        "steps": training.get("steps"),
        "imitation_steps": training.get("imitation_steps"),
        "reinforce_steps": training.get("reinforce_steps"),
        "wall_time_s": training.get("wall_time_s"),
        "hardware": training.get("hardware"),
        "families": training.get("config", {}).get("families"),
        "started_from": training.get("started_from"),
    }


def export_checkpoint(
    trainer: Trainer,
    directory: str | Path,
    network: PolicyNetwork,
    evaluation: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The served checkpoint of ``network``, with a card saying how it was trained."""
    config = trainer.config
    card = {
        "version": f"{time.strftime('%Y%m%d')}-s{config.seed}-step{trainer.step}",
        "training": {
            "config": config.to_dict(),
            "seed": config.seed,
            "steps": trainer.step,
            "imitation_steps": min(trainer.step, config.imitation_steps),
            "reinforce_steps": max(0, trainer.step - config.imitation_steps),
            "baseline_replacements": trainer.baseline.replacements,
            "wall_time_s": round(trainer.wall_time, 1),
            "processes": trainer.world,
            # Where the steps ran, not where the export runs (a run resumed to export only).
            "hardware": trainer.training_hardware or current_hardware(),
            # the checkpoint these steps started from and how it was trained, so that the
            # card's steps and hours add up to the whole model's (None: from scratch)
            "started_from": trainer.started_from,
        },
        "evaluation": evaluation or {},
    }
    return save_checkpoint(directory, network, card)
