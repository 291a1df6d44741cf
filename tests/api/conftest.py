"""Fixtures of the API tests: a small random-weight checkpoint, in-process apps, a real server."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from pathlib import Path

import pytest

from service.api import create_app
from service.api.settings import ApiSettings
from service.policy.checkpoint import random_checkpoint

from .helpers import ServerProcess, TestClient, running_server


@pytest.fixture(scope="session", autouse=True)
def _job_store_in_a_temporary_directory(tmp_path_factory) -> Iterator[None]:
    """Apps built from default settings keep their job store in a temporary directory."""
    patch = pytest.MonkeyPatch()
    patch.setenv("GNPN_DATA_DIR", str(tmp_path_factory.mktemp("job-data")))
    yield
    patch.undo()


@pytest.fixture(scope="session")
def model_dir(tmp_path_factory) -> Path:
    directory = tmp_path_factory.mktemp("model")
    random_checkpoint(directory, seed=3)
    return directory


@pytest.fixture(scope="session")
def model_card(model_dir) -> dict:
    return json.loads((model_dir / "card.json").read_text())


@pytest.fixture
def make_settings(model_dir, tmp_path):
    def make(**overrides) -> ApiSettings:
        values = {
            "model_path": model_dir,
            "data_dir": tmp_path / "data",  # the job store's file: never the user's own
            "isolate_routing": False,  # in-process LKH starts faster; test_faults isolates
            "solve_concurrency": 2,
            "search_workers": 0,  # helper processes cost a start-up; test_parallel_search runs them
            **overrides,
        }
        return ApiSettings(**values)

    return make


@pytest.fixture
def make_client(make_settings):
    """``with make_client(max_tasks=10) as client:`` an app with its lifespan running."""

    @contextlib.contextmanager
    def make(solver_loader=None, **overrides) -> Iterator[TestClient]:
        app = create_app(make_settings(**overrides), solver_loader=solver_loader)
        with TestClient(app, raise_server_exceptions=False) as client:
            yield client

    return make


@pytest.fixture
def client(make_client) -> Iterator[TestClient]:
    with make_client() as c:
        yield c


@pytest.fixture(scope="session")
def server(model_dir, tmp_path_factory) -> Iterator[ServerProcess]:
    """A real uvicorn process shared by the tests that only send requests to it."""
    with running_server(
        model_dir,
        tmp_path_factory.mktemp("server-logs"),
        # room for limits that are never reached (max_iterations ends those searches)
        max_time_limit_ms=300_000,
        solve_concurrency=2,
    ) as process:
        yield process
