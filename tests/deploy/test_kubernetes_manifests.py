"""deploy/kubernetes: valid against the Kubernetes schemas (offline, kubernetes-validate) and
consistent with the image and the service's settings."""

from __future__ import annotations

import json
import re
from pathlib import Path

import kubernetes_validate
import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
MANIFESTS = REPO / "deploy" / "kubernetes"
#: A release whose schemas kubernetes-validate bundles (autoscaling/v2 and policy/v1 are GA).
K8S_VERSION = "1.32.0"
#: Peak memory of one container (server + 2 LKH worker processes, 2 CPUs) measured with
#: `python3 deploy/docker/check_image.py --measure-memory`: 896 MiB (cgroup peak) with 2
#: concurrent 5000-task requests, the largest GNPN_MAX_TASKS allows by default.
MEASURED_PEAK_MIB = 896
MAX_TIME_LIMIT_S = 30


def _load(name: str) -> dict:
    (document,) = list(yaml.safe_load_all((MANIFESTS / name).read_text()))
    return document


DEPLOYMENT = _load("deployment.yaml")
SERVICE = _load("service.yaml")
HPA = _load("hpa.yaml")
PDB = _load("pdb.yaml")
POD = DEPLOYMENT["spec"]["template"]
(CONTAINER,) = POD["spec"]["containers"]
ENV = {item["name"]: item for item in CONTAINER["env"]}


def _mebibytes(quantity: str) -> float:
    number, unit = re.fullmatch(r"(\d+)(Mi|Gi)", quantity).groups()
    return int(number) * (1024 if unit == "Gi" else 1)


@pytest.mark.parametrize("name", ["deployment.yaml", "service.yaml", "hpa.yaml", "pdb.yaml"])
def test_each_manifest_is_valid_against_the_kubernetes_schema(name):
    """Every document validates strictly (no unknown fields) against the pinned release."""
    for document in yaml.safe_load_all((MANIFESTS / name).read_text()):
        assert kubernetes_validate.validate(document, K8S_VERSION, strict=True)


def test_the_validator_rejects_a_misspelled_field():
    """The schema check is real: a typo in a probe is a ValidationError."""
    broken = json.loads(json.dumps(DEPLOYMENT))
    broken["spec"]["template"]["spec"]["containers"][0]["readinessProbe"]["httpGet"]["pth"] = "/"
    with pytest.raises(kubernetes_validate.ValidationError):
        kubernetes_validate.validate(broken, K8S_VERSION, strict=True)


def test_kustomization_applies_every_manifest_and_sets_the_image():
    """kustomization.yaml lists the four manifests and rewrites the Deployment's image."""
    kustomization = yaml.safe_load((MANIFESTS / "kustomization.yaml").read_text())
    assert kustomization["resources"] == [
        "deployment.yaml",
        "service.yaml",
        "hpa.yaml",
        "pdb.yaml",
    ]
    (image,) = kustomization["images"]
    assert CONTAINER["image"].split(":")[0] == image["name"] == "gnpn"


def test_probes_use_healthz_for_liveness_and_readyz_for_readiness():
    """startup and liveness on /healthz, readiness on /readyz, all on the container's port."""
    assert CONTAINER["startupProbe"]["httpGet"]["path"] == "/healthz"
    assert CONTAINER["livenessProbe"]["httpGet"]["path"] == "/healthz"
    assert CONTAINER["readinessProbe"]["httpGet"]["path"] == "/readyz"
    (port,) = CONTAINER["ports"]
    assert port == {"name": "http", "containerPort": 8000, "protocol": "TCP"}
    for probe in ("startupProbe", "livenessProbe", "readinessProbe"):
        assert CONTAINER[probe]["httpGet"]["port"] == "http"
    startup = CONTAINER["startupProbe"]
    assert startup["periodSeconds"] * startup["failureThreshold"] >= 60


def test_the_container_runs_non_root_on_a_read_only_root_fs():
    """uid 10001 (the image's USER), non-root enforced, read-only root fs, no privilege
    escalation, every capability dropped, and an emptyDir as the only writable path /tmp."""
    pod_security = POD["spec"]["securityContext"]
    security = CONTAINER["securityContext"]
    assert pod_security["runAsNonRoot"] is True and pod_security["runAsUser"] == 10001
    assert security["runAsNonRoot"] is True and security["runAsUser"] == 10001
    assert security["readOnlyRootFilesystem"] is True
    assert security["allowPrivilegeEscalation"] is False
    assert security["capabilities"] == {"drop": ["ALL"]}
    assert "USER 10001:10001" in (REPO / "Dockerfile").read_text()
    (mount,) = CONTAINER["volumeMounts"]
    (volume,) = POD["spec"]["volumes"]
    assert mount == {"name": "tmp", "mountPath": "/tmp"} and volume["name"] == "tmp"
    assert "emptyDir" in volume


def test_solve_concurrency_is_the_cpu_limit():
    """GNPN_SOLVE_CONCURRENCY comes from limits.cpu (divisor 1), a whole number of CPUs, so
    the value is exactly the limit; requests = limits (Guaranteed QoS)."""
    source = ENV["GNPN_SOLVE_CONCURRENCY"]["valueFrom"]["resourceFieldRef"]
    assert source == {"containerName": CONTAINER["name"], "resource": "limits.cpu", "divisor": "1"}
    resources = CONTAINER["resources"]
    assert re.fullmatch(r"[1-9]\d*", resources["limits"]["cpu"])
    assert resources["requests"] == resources["limits"]
    assert ENV["GNPN_TORCH_THREADS"]["value"] == "1"


def test_the_memory_limit_covers_the_measured_peak_with_headroom():
    """limits.memory >= 1.5 x the measured peak (896 MiB with two 5000-task solves)."""
    limit = _mebibytes(CONTAINER["resources"]["limits"]["memory"])
    assert limit >= 1.5 * MEASURED_PEAK_MIB


def test_termination_grace_outlasts_the_longest_request():
    """preStop pause + --graceful-timeout < terminationGracePeriodSeconds, and the graceful
    timeout is longer than the largest time_limit_ms the Deployment allows."""
    assert int(ENV["GNPN_MAX_TIME_LIMIT_MS"]["value"]) == MAX_TIME_LIMIT_S * 1000
    command = CONTAINER["command"]
    assert command[:2] == ["gnpn", "serve"] and "--workers" not in command
    graceful = float(command[command.index("--graceful-timeout") + 1])
    pause = int(CONTAINER["lifecycle"]["preStop"]["exec"]["command"][1])
    assert MAX_TIME_LIMIT_S < graceful
    assert pause + graceful < POD["spec"]["terminationGracePeriodSeconds"]


def test_no_service_links_that_would_read_as_gnpn_settings():
    """enableServiceLinks is off: a Service named gnpn would inject GNPN_PORT etc."""
    assert POD["spec"]["enableServiceLinks"] is False
    assert POD["spec"]["automountServiceAccountToken"] is False


def test_the_service_and_the_budget_select_the_pods():
    """The Service routes port 80 to the pods' http port; PDB and Deployment select the same
    labels, and the PDB keeps one replica of HPA's minimum."""
    labels = POD["metadata"]["labels"]
    assert DEPLOYMENT["spec"]["selector"]["matchLabels"] == labels
    assert SERVICE["spec"]["selector"] == labels
    assert SERVICE["spec"]["ports"] == [
        {"name": "http", "port": 80, "targetPort": "http", "protocol": "TCP"}
    ]
    assert PDB["apiVersion"] == "policy/v1" and PDB["spec"]["selector"]["matchLabels"] == labels
    assert 1 <= PDB["spec"]["minAvailable"] < HPA["spec"]["minReplicas"]


def test_the_autoscaler_scales_the_deployment_on_cpu():
    """autoscaling/v2 on average CPU utilization of the gnpn Deployment, at least 2 replicas."""
    assert HPA["apiVersion"] == "autoscaling/v2"
    assert HPA["spec"]["scaleTargetRef"] == {
        "apiVersion": "apps/v1",
        "kind": "Deployment",
        "name": DEPLOYMENT["metadata"]["name"],
    }
    (metric,) = HPA["spec"]["metrics"]
    assert metric["type"] == "Resource" and metric["resource"]["name"] == "cpu"
    assert metric["resource"]["target"]["type"] == "Utilization"
    assert 0 < metric["resource"]["target"]["averageUtilization"] <= 100
    assert 2 <= HPA["spec"]["minReplicas"] <= DEPLOYMENT["spec"]["replicas"]
    assert HPA["spec"]["maxReplicas"] > HPA["spec"]["minReplicas"]


def test_prometheus_scrapes_metrics_on_the_container_port():
    """The pod annotations point a Prometheus at /metrics on port 8000."""
    annotations = POD["metadata"]["annotations"]
    assert annotations["prometheus.io/scrape"] == "true"
    assert annotations["prometheus.io/path"] == "/metrics"
    assert int(annotations["prometheus.io/port"]) == CONTAINER["ports"][0]["containerPort"]
