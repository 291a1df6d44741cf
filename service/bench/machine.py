"""What a result was measured on: hardware, load, versions, date and commit."""

from __future__ import annotations

import datetime as dt
import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

from ..hardware import cpu_model

_PACKAGES = ("numpy", "torch", "elkai", "ortools", "matplotlib", "httpx", "gnpn")


def _git(*args: str) -> str | None:
    root = Path(__file__).resolve().parents[2]
    try:
        result = subprocess.run(
            ["git", *args], cwd=root, capture_output=True, text=True, timeout=10, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return None
    # Only the trailing newline goes: porcelain lines start with their status column, which a
    # leading space is part of (" M path").
    return result.stdout.rstrip("\n")


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def _torch_threads() -> int | None:
    # Only reported when torch is already loaded: importing it just to ask would cost seconds.
    torch = sys.modules.get("torch")
    return torch.get_num_threads() if torch is not None else None


def finish_machine_info(machine: dict[str, Any]) -> dict[str, Any]:
    """Add what is only known once the run is over: torch's threads, the load at the end."""
    machine["torch_threads"] = _torch_threads()
    machine["load_average_end_1_5_15"] = [round(x, 2) for x in os.getloadavg()]
    return machine


#: Where the benchmarks write their own results and logs: a run that is writing there (the
#: tracked log of ``benchmarks/run_all.sh``, an earlier table of the same script) has not
#: changed what it measures, so these paths do not make the source "dirty".
RESULTS_PATH = "benchmarks/results"


def dirty_paths(porcelain: str) -> list[str]:
    """The changed paths of ``git status --porcelain`` output that are not benchmark results."""
    paths = []
    for line in porcelain.splitlines():
        path = line[3:].split(" -> ")[-1].strip('"')
        if path and not (path == RESULTS_PATH or path.startswith(RESULTS_PATH + "/")):
            paths.append(path)
    return paths


def machine_info() -> dict[str, Any]:
    """Hardware, load at the start, versions, date and commit of a run."""
    status = _git("status", "--porcelain")
    changed = dirty_paths(status) if status is not None else None
    return {
        "date_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "cpu_model": cpu_model(),
        "cpu_cores": os.cpu_count(),
        "load_average_1_5_15": [round(x, 2) for x in os.getloadavg()],
        "niceness": os.nice(0),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "versions": {name: _version(name) for name in _PACKAGES},
        "torch_threads": _torch_threads(),
        "git_commit": _git("rev-parse", "HEAD"),
        "git_dirty": bool(changed) if changed is not None else None,
        "git_dirty_paths": changed[:20] if changed else [],
    }
