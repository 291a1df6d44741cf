"""Fixtures of the job store tests: a real SQLite file and a real PostgreSQL database."""

from __future__ import annotations

import pytest

from service.jobs import open_store

from .postgres import postgres, postgres_url  # noqa: F401 (fixtures)


@pytest.fixture(params=["sqlite", "postgresql"])
def store(request, tmp_path):
    """A migrated, empty store of each kind."""
    if request.param == "sqlite":
        url = f"sqlite://{tmp_path / 'jobs.sqlite3'}"
    else:
        url = request.getfixturevalue("postgres_url")
    opened = open_store(url)
    opened.migrate()
    yield opened
    opened.close()
