"""The Dockerfile (no Docker engine here): its promises, checked statically and by running its
health check against a real server."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib

from .helpers import REPO

DOCKERFILE = (REPO / "Dockerfile").read_text()


def _instructions(keyword: str) -> list[str]:
    joined = DOCKERFILE.replace("\\\n", " ")
    return [line.split(None, 1)[1] for line in joined.splitlines()
            if line.strip().upper().startswith(keyword + " ")]


def test_slim_base_cpu_torch_at_the_projects_pin():
    """python:3.11-slim, torch from the CPU index at exactly pyproject's pin."""
    assert _instructions("FROM") == ["python:3.11-slim"]
    pins = [d for d in tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
            ["dependencies"] if d.startswith("torch")]
    assert pins == ["torch==2.13.0"]
    (torch_step,) = [r for r in _instructions("RUN") if "torch" in r]
    assert "download.pytorch.org/whl/cpu" in torch_step and pins[0] in torch_step


def test_the_install_is_the_makefiles():
    """The project is installed with `pip install -e .`, as the Makefile does (without dev)."""
    assert "pip install -e ." in _instructions("RUN")
    assert "pip install --quiet -e '.[dev]'" in (REPO / "Makefile").read_text()


def test_project_and_model_store_are_baked_in():
    """service/ and model_store/ are copied, and .dockerignore keeps neither out."""
    copies = _instructions("COPY")
    assert "service/ service/" in copies and "model_store/ model_store/" in copies
    ignored = (REPO / ".dockerignore").read_text().split()
    assert not {"service", "model_store", "pyproject.toml", "README.md"} & set(ignored)
    assert ".venv" in ignored and ".git" in ignored


def test_runs_as_a_non_root_user():
    """The last USER is not root."""
    users = _instructions("USER")
    assert users and users[-1] not in ("root", "0")


def test_exec_form_cmd_serves_on_all_interfaces():
    """CMD is exec form (gnpn gets SIGTERM as PID 1) running gnpn serve on 0.0.0.0:8000."""
    (cmd,) = _instructions("CMD")
    assert json.loads(cmd) == ["gnpn", "serve", "--host", "0.0.0.0", "--port", "8000"]
    assert _instructions("EXPOSE") == ["8000"]


def test_the_healthcheck_probes_healthz(server):
    """HEALTHCHECK runs a python one-liner on /healthz: 0 against a live server, not against a
    dead port."""
    (healthcheck,) = _instructions("HEALTHCHECK")
    command = json.loads(healthcheck[healthcheck.index("CMD") + 3:])
    assert command[:2] == ["python", "-c"] and "/healthz" in command[2]
    live = command[2].replace("http://127.0.0.1:8000", server.url)
    assert subprocess.run([sys.executable, "-c", live], timeout=30).returncode == 0
    dead = re.sub(r":\d+/healthz", ":9/healthz", live)
    completed = subprocess.run([sys.executable, "-c", dead], capture_output=True, timeout=30)
    assert completed.returncode != 0
