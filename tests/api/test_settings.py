"""Settings come from GNPN_* environment variables, read by the app factory."""

from __future__ import annotations

import logging

import pytest
from pydantic import ValidationError

from service.api import create_app
from service.api.settings import ApiSettings, load_settings
from service.factory import DEFAULT_MODEL_PATH


def test_defaults_match_the_documented_settings(monkeypatch):
    """Shipped model, 5000 tasks, 500 robots, no API key unless configured (docs/api.md)."""
    for name in ApiSettings.model_fields:
        monkeypatch.delenv(f"GNPN_{name.upper()}", raising=False)
    settings = ApiSettings()
    assert settings.model_path == DEFAULT_MODEL_PATH
    assert (settings.max_tasks, settings.max_robots) == (5000, 500)
    assert settings.api_key is None and settings.isolate_routing is True
    assert settings.torch_threads == 1 and settings.solve_concurrency >= 1


def test_the_factory_reads_the_environment_when_called(monkeypatch, tmp_path):
    """Environment set after import is what the app uses (nothing is read at import)."""
    monkeypatch.setenv("GNPN_MAX_TASKS", "17")
    monkeypatch.setenv("GNPN_API_KEY", "key-9f3e")
    monkeypatch.setenv("GNPN_MODEL_PATH", str(tmp_path))
    app = create_app()
    assert app.state.settings.max_tasks == 17
    assert app.state.settings.api_key.get_secret_value() == "key-9f3e"
    assert app.state.settings.model_path == tmp_path
    assert "key-9f3e" not in repr(app.state.settings)  # the key is a SecretStr


def test_an_empty_api_key_means_no_key(monkeypatch):
    """GNPN_API_KEY= (empty, as compose files write it) disables authentication."""
    monkeypatch.setenv("GNPN_API_KEY", "")
    assert ApiSettings().api_key is None


@pytest.mark.parametrize(
    ("name", "value"), [("MAX_TASKS", "-1"), ("TORCH_THREADS", "0"), ("MAX_BODY_BYTES", "ten")]
)
def test_invalid_settings_fail_at_start(monkeypatch, name, value):
    """A nonsensical setting stops the factory with a message naming it."""
    monkeypatch.setenv(f"GNPN_{name}", value)
    with pytest.raises(ValidationError, match=name.lower()):
        create_app()


def test_unknown_settings_are_warned_about(monkeypatch, caplog):
    """A misspelt GNPN_ variable is named in a warning instead of being silently ignored."""
    monkeypatch.setenv("GNPN_MAX_TASK", "10")
    with caplog.at_level(logging.WARNING, logger="gnpn.api"):
        load_settings()
    assert any("GNPN_MAX_TASK" in r.getMessage() for r in caplog.records)
