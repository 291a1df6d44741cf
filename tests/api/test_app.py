"""The app factory and the API package's boundaries."""

from __future__ import annotations

import subprocess
import sys

from service.api import create_app

from .helpers import REPO, TestClient, allocate_body, heuristic_loader


def test_importing_and_building_the_app_loads_no_torch():
    """service.api and create_app() pull in neither torch nor the trainer: the model is loaded
    in the lifespan, through service.policy."""
    code = (
        "import sys; from service.api import create_app; create_app()\n"
        "print(sorted(m for m in ('torch', 'service.policy', 'service.training') "
        "if m in sys.modules))"
    )
    completed = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=600
    )
    assert completed.stdout.strip() == "[]", completed.stderr


def test_the_api_package_never_imports_torch_itself():
    """No module of service/api imports torch directly (it comes through service.policy)."""
    for path in (REPO / "service" / "api").glob("*.py"):
        for line in path.read_text().splitlines():
            stripped = line.strip()
            assert not stripped.startswith(("import torch", "from torch")), (path, line)


def test_apps_are_independent(make_settings):
    """Two apps from the factory share no state: settings, metrics and engine are their own."""
    first = create_app(make_settings(max_tasks=5), solver_loader=heuristic_loader())
    second = create_app(make_settings(max_tasks=7), solver_loader=heuristic_loader())
    assert first.state.settings.max_tasks == 5 and second.state.settings.max_tasks == 7
    assert first.state.metrics is not second.state.metrics
    with TestClient(first) as client:
        assert client.post("/allocate", json=allocate_body(3, 1)).status_code == 200
    with TestClient(second) as client:
        assert 'route="/allocate"' not in client.get("/metrics").text


def test_an_injected_solver_serves_requests(make_client):
    """A prebuilt solver loader (tests, other allocators) replaces the checkpoint loader, and
    its allocator's name/version/sha256 are what the responses report."""
    with make_client(heuristic_loader()) as client:
        answer = client.post("/allocate", json=allocate_body(8, 2)).json()
    assert answer["model"] == {
        "name": "test-heuristic",
        "version": "0",
        "sha256": "0" * 64,
        "allocated_by": "test-heuristic",
    }
