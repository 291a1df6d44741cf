"""deploy/kubernetes/postgres: the Component that points the replicas at a shared PostgreSQL
job store through a Secret; the patched Deployment still validates."""

from __future__ import annotations

import copy
import os
import shutil
import subprocess

import kubernetes_validate
import pytest
import yaml

from service.api.settings import ApiSettings

from .test_kubernetes_manifests import DEPLOYMENT, K8S_VERSION, MANIFESTS

COMPONENT = MANIFESTS / "postgres"


def _patched() -> dict:
    """The base Deployment with the Component's JSON 6902 operations applied (each is an
    'add' to the first container's env list)."""
    deployment = copy.deepcopy(DEPLOYMENT)
    operations = yaml.safe_load((COMPONENT / "job-store.yaml").read_text())
    for operation in operations:
        assert operation["op"] == "add"
        assert operation["path"] == "/spec/template/spec/containers/0/env/-"
        deployment["spec"]["template"]["spec"]["containers"][0]["env"].append(operation["value"])
    return deployment


def _env(deployment: dict) -> dict:
    (container,) = deployment["spec"]["template"]["spec"]["containers"]
    return {item["name"]: item for item in container["env"]}


def test_the_component_targets_the_deployment_and_reads_the_store_from_a_secret():
    """A kustomize Component patching the gnpn Deployment: GNPN_JOB_STORE from the Secret
    gnpn-job-store (never a literal URL with a password), and every name is a real setting."""
    component = yaml.safe_load((COMPONENT / "kustomization.yaml").read_text())
    assert component["kind"] == "Component"
    (patch,) = component["patches"]
    assert patch["target"]["kind"] == "Deployment" and patch["target"]["name"] == "gnpn"
    env = _env(_patched())
    assert env["GNPN_JOB_STORE"]["valueFrom"]["secretKeyRef"] == {
        "name": "gnpn-job-store",
        "key": "url",
    }
    settings = {"GNPN_" + name.upper() for name in ApiSettings.model_fields}
    assert set(env) <= settings
    assert float(env["GNPN_JOB_LEASE_S"]["value"]) <= 25  # another pod takes over within 30 s


def test_the_patched_deployment_is_valid_against_the_kubernetes_schema():
    """Strict validation of the Deployment the Component produces."""
    assert kubernetes_validate.validate(_patched(), K8S_VERSION, strict=True)


def test_the_base_keeps_its_job_store_on_the_writable_tmp():
    """Without the Component each pod keeps its jobs in SQLite under /tmp, the only writable
    path of the read-only root file system."""
    assert _env(DEPLOYMENT)["GNPN_DATA_DIR"]["value"].startswith("/tmp/")


@pytest.mark.skipif(shutil.which("kubectl") is None, reason="kubectl is not installed")
def test_kustomize_builds_an_overlay_with_the_component(tmp_path):
    """`kubectl kustomize` of an overlay (base + Component) gives the same Deployment."""
    overlay = {
        "resources": [os.path.relpath(MANIFESTS, tmp_path)],
        "components": [os.path.relpath(COMPONENT, tmp_path)],
    }
    (tmp_path / "kustomization.yaml").write_text(yaml.safe_dump(overlay))
    built = subprocess.run(
        ["kubectl", "kustomize", str(tmp_path)], capture_output=True, text=True, timeout=60
    )
    assert built.returncode == 0, built.stderr
    (deployment,) = [d for d in yaml.safe_load_all(built.stdout) if d["kind"] == "Deployment"]
    assert _env(deployment) == _env(_patched())
