"""The header every hardening benchmark writes: date, machine, commit (clean or dirty) and the
sha256 of the model it measured (from the shipped card, checked against the weights file)."""

from __future__ import annotations

import hashlib
import json
import os
import platform
from pathlib import Path

from service.bench.machine import _git, cpu_model, dirty_paths
from service.factory import DEFAULT_MODEL_PATH

REPO = Path(__file__).resolve().parents[2]
RESULTS = REPO / "benchmarks" / "results" / "hardening"


def model_sha256(model_dir: Path = DEFAULT_MODEL_PATH) -> str:
    """sha256 of model.safetensors; it must equal the card's ``weights_sha256``."""
    digest = hashlib.sha256((model_dir / "model.safetensors").read_bytes()).hexdigest()
    card = json.loads((model_dir / "card.json").read_text())
    if card.get("weights_sha256") != digest:
        raise RuntimeError(f"{model_dir}: weights do not match the card")
    return digest


def header(title: str, command: str) -> list[str]:
    status = _git("status", "--porcelain")
    commit = _git("rev-parse", "HEAD") or "unknown"
    # Results and logs being written (this tool's own, or another run's) do not count.
    changed = dirty_paths(status or "")
    state = f"dirty: uncommitted changes to {', '.join(changed[:5])}" if changed else "clean"
    return [
        f"# {title}",
        "",
        f"`{command}`",
        "",
        f"- commit: {commit} ({state})",
        f"- model: {DEFAULT_MODEL_PATH.name}, sha256 {model_sha256()}",
        f"- machine: {cpu_model()}, {os.cpu_count()} cores, load average "
        f"{os.getloadavg()[0]:.2f}, Python {platform.python_version()}",
        "",
    ]


def write(name: str, lines: list[str]) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / name
    path.write_text("\n".join(lines).rstrip() + "\n")
    return path
