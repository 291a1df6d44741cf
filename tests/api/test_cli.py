"""``gnpn serve`` and ``gnpn openapi`` as registered subcommands."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from service.api import cli as api_cli
from service.api.metrics import MULTIPROCESS_ENV
from service.cli import build_parser

from .helpers import REPO


def test_serve_parses_its_options():
    """serve takes --host, --port, --workers and --model and dispatches to the API's serve."""
    argv = ["serve", "--host", "127.0.0.1", "--port", "9001", "--workers", "3", "--model", "m"]
    args = build_parser(argv).parse_args(argv)
    assert (args.host, args.port, args.workers, args.model) == ("127.0.0.1", 9001, 3, "m")
    assert args.func is api_cli._serve


def test_serve_defaults_to_loopback_and_one_worker():
    """Without options: 127.0.0.1:8000, one worker, the configured or shipped model."""
    args = build_parser(["serve"]).parse_args(["serve"])
    assert (args.host, args.port, args.workers, args.model) == ("127.0.0.1", 8000, 1, None)


def test_openapi_prints_the_committed_spec():
    """`gnpn openapi` writes exactly openapi/openapi.json (what `make openapi` commits)."""
    completed = subprocess.run(
        [sys.executable, "-m", "service.cli", "openapi"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
        timeout=600,  # a hang guard: a loaded machine imports slowly
    )
    assert completed.stdout == (REPO / "openapi" / "openapi.json").read_text()
    assert json.loads(completed.stdout)["paths"]["/allocate"]["post"]["operationId"] == "allocate"


def test_openapi_does_not_load_torch():
    """Printing the spec needs no model: torch is never imported."""
    code = (
        "import sys, io, contextlib; from service.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()): main(['openapi'])\n"
        "print('torch' in sys.modules)"
    )
    completed = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=600
    )
    assert completed.stdout.strip() == "False", completed.stderr


def test_several_workers_share_a_fresh_metrics_directory(monkeypatch, tmp_path):
    """--workers N > 1 sets up prometheus multiprocess mode; stale values are cleared."""
    monkeypatch.setenv(MULTIPROCESS_ENV, "")  # recorded, so the variable is restored afterwards
    monkeypatch.delenv(MULTIPROCESS_ENV)
    api_cli._prepare_multiprocess_metrics(workers=1)
    assert MULTIPROCESS_ENV not in os.environ
    api_cli._prepare_multiprocess_metrics(workers=2)
    assert os.path.isdir(os.environ[MULTIPROCESS_ENV])
    stale = tmp_path / "counter_123.db"
    stale.write_bytes(b"old")
    monkeypatch.setenv(MULTIPROCESS_ENV, str(tmp_path))
    api_cli._prepare_multiprocess_metrics(workers=2)
    assert not stale.exists()
