"""The Dockerfile: its promises, checked statically and by running its health check against a
real server. `make docker-test` (deploy/docker/) checks the built image in real containers."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib

from .helpers import REPO

DOCKERFILE = (REPO / "Dockerfile").read_text()
BUILD_SCRIPT = (REPO / "deploy" / "docker" / "build-image.sh").read_text()


def _logical_lines() -> list[str]:
    # Docker drops comment lines, also inside a continued instruction, before joining.
    lines = [line for line in DOCKERFILE.splitlines() if not line.lstrip().startswith("#")]
    return "\n".join(lines).replace("\\\n", " ").splitlines()


def _instructions(keyword: str) -> list[str]:
    return [
        line.split(None, 1)[1]
        for line in _logical_lines()
        if line.strip().upper().startswith(keyword + " ")
    ]


def _stages() -> list[str]:
    """The text of each build stage, in order."""
    return re.split(r"^FROM ", DOCKERFILE, flags=re.M)[1:]


def test_slim_base_by_default_and_a_local_base_by_build_arg():
    """Both stages start FROM ${BASE_IMAGE}, which defaults to python:3.11-slim."""
    assert "BASE_IMAGE=python:3.11-slim" in _instructions("ARG")
    assert _instructions("FROM") == ["${BASE_IMAGE} AS build", "${BASE_IMAGE}"]
    assert "python3 -m venv /opt/venv" in _instructions("RUN")


def test_cpu_torch_at_the_projects_pin_online_and_from_the_wheelhouse():
    """torch==pyproject's pin: alone from PyTorch's CPU index, or with WHEELHOUSE set, only from
    the wheelhouse, with the rest of the locked runtime set (requirements/runtime.txt)."""
    pins = [
        d
        for d in tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
        if d.startswith("torch")
    ]
    assert pins == ["torch==2.13.0"]
    assert pins[0] in (REPO / "requirements" / "runtime.txt").read_text().splitlines()
    (torch_step,) = [r for r in _instructions("RUN") if "torch==" in r]
    assert f"--no-deps --index-url https://download.pytorch.org/whl/cpu {pins[0]}" in torch_step
    assert "--no-index --find-links /wheels -r /src/requirements/runtime.txt" in torch_step
    assert 'if [ -n "$WHEELHOUSE" ]' in torch_step
    assert "WHEELHOUSE=" in _instructions("ARG")
    assert "${WHEELHOUSE:-pyproject.toml} /wheels/" in _instructions("COPY")


def test_the_image_installs_the_lock_and_the_project_without_deps():
    """The build stage installs the locked pip and runtime set from requirements/, then the
    project (not editable, no extras) with --no-deps and the locked build backend; `pip check`
    passes before pip goes."""
    assert "requirements/runtime.txt requirements/build.txt /src/requirements/" in (
        _instructions("COPY")
    )
    (lock_step,) = [r for r in _instructions("RUN") if "requirements/runtime.txt" in r]
    assert lock_step.count("-r /src/requirements/build.txt") == 2  # online and offline
    assert lock_step.count("-r /src/requirements/runtime.txt") == 2
    (install,) = [r for r in _instructions("RUN") if "/src;" in r and "pip install" in r]
    assert install.count("--no-deps") == 2
    assert install.count("--build-constraint /src/requirements/build.txt") == 2
    assert "pip check" in install


def test_the_project_is_installed_without_dev_extras_and_no_installer_is_left():
    """`pip install /src` (not editable, no extras) in the build stage, then pip goes."""
    (install,) = [r for r in _instructions("RUN") if "/src;" in r and "pip install" in r]
    assert "--no-index --find-links /wheels" in install and "/src;" in install
    assert "-e " not in install and "[dev]" not in install
    assert "pip uninstall --yes pip setuptools wheel" in install
    assert "PIP_NO_CACHE_DIR=1" in DOCKERFILE


def test_the_runtime_stage_takes_only_the_venv_and_the_checkpoint():
    """The final stage copies /opt/venv from the build stage and model_store/, no wheels."""
    runtime = _stages()[-1]
    copies = re.findall(r"^COPY (.+)$", runtime, flags=re.M)
    assert copies == ["--from=build /opt/venv /opt/venv", "model_store/ /app/model_store/"]
    assert "/wheels" not in runtime and "/src" not in runtime
    assert "PATH=/opt/venv/bin:$PATH" in runtime


def test_the_model_path_does_not_depend_on_the_package_location():
    """GNPN_MODEL_PATH points at the copied checkpoint (the package is not under /app)."""
    assert "GNPN_MODEL_PATH=/app/model_store/gnpn" in DOCKERFILE
    assert (REPO / "model_store" / "gnpn" / "card.json").is_file()


def test_the_context_holds_the_project_and_never_the_wheelhouse():
    """.dockerignore lets in only what the Dockerfile copies, never the wheelhouse; the
    wheelhouse is git-ignored, and the offline build sends it with its own context."""
    patterns = [
        line.strip()
        for line in (REPO / ".dockerignore").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    assert patterns[0] == "*"  # an allow-list: .git, .venv, caches, tests... all stay out
    allowed = {p[1:] for p in patterns if p.startswith("!")}
    assert allowed == {
        "Dockerfile",
        "pyproject.toml",
        "requirements/runtime.txt",
        "requirements/build.txt",
        "README.md",
        "service",
        "model_store",
    }
    assert {"**/wheelhouse", "**/__pycache__"} <= set(patterns)
    assert "deploy/docker/wheelhouse/" in (REPO / ".gitignore").read_text().split()
    assert (
        "WHEELHOUSE_REL=deploy/docker/wheelhouse"
        in (REPO / "deploy" / "docker" / "common.sh").read_text()
    )
    assert '--build-arg WHEELHOUSE="$WHEELHOUSE_REL"' in BUILD_SCRIPT
    assert 'service model_store "$WHEELHOUSE_REL"' in BUILD_SCRIPT
    assert "requirements/runtime.txt requirements/build.txt" in BUILD_SCRIPT


def test_runs_as_the_non_root_uid_10001():
    """The last USER is the numeric 10001 (runAsNonRoot can check it), created as gnpn."""
    assert _instructions("USER")[-1] == "10001:10001"
    (user_step,) = [r for r in _instructions("RUN") if "useradd" in r]
    assert "--uid 10001" in user_step and "--gid 10001" in user_step


def test_exec_form_cmd_serves_on_all_interfaces():
    """CMD is exec form (gnpn gets SIGTERM as PID 1) running gnpn serve on 0.0.0.0:8000."""
    (cmd,) = _instructions("CMD")
    assert json.loads(cmd) == ["gnpn", "serve", "--host", "0.0.0.0", "--port", "8000"]
    assert _instructions("EXPOSE") == ["8000"]


def test_the_healthcheck_probes_healthz(server):
    """HEALTHCHECK runs a python one-liner on /healthz: 0 against a live server, not against a
    dead port."""
    (healthcheck,) = _instructions("HEALTHCHECK")
    command = json.loads(healthcheck[healthcheck.index("CMD") + 3 :])
    assert command[:2] == ["python", "-c"] and "/healthz" in command[2]
    live = command[2].replace("http://127.0.0.1:8000", server.url)
    assert subprocess.run([sys.executable, "-c", live], timeout=300).returncode == 0
    dead = re.sub(r":\d+/healthz", ":9/healthz", live)
    completed = subprocess.run([sys.executable, "-c", dead], capture_output=True, timeout=300)
    assert completed.returncode != 0
