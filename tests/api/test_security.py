"""The optional API key: Bearer auth on /allocate and /models, probes open, constant time."""

from __future__ import annotations

import secrets

import pytest

from .helpers import allocate_body, assert_problem

KEY = "s3cr3t-key-with-enough-entropy"


@pytest.fixture
def keyed_client(make_client):
    with make_client(api_key=KEY) as client:
        yield client


@pytest.mark.parametrize(
    "headers",
    [
        {},
        {"Authorization": "Bearer wrong"},
        {"Authorization": f"Basic {KEY}"},
        {"Authorization": f"Bearer {KEY}x"},
        {"Authorization": "Bearer "},
    ],
    ids=["missing", "wrong key", "wrong scheme", "key plus a byte", "empty key"],
)
def test_protected_routes_need_the_key(keyed_client, headers):
    """/allocate and /models answer 401 problem+json with WWW-Authenticate without the key."""
    for response in (
        keyed_client.post("/allocate", json=allocate_body(), headers=headers),
        keyed_client.get("/models", headers=headers),
    ):
        problem = assert_problem(response, 401, "unauthorized")
        assert response.headers["www-authenticate"] == "Bearer"
        assert KEY not in response.text
        assert "Bearer" in problem["detail"]


def test_the_right_key_is_let_in(keyed_client):
    """With 'Authorization: Bearer <key>' both protected routes answer 200."""
    headers = {"Authorization": f"Bearer {KEY}"}
    assert keyed_client.post("/allocate", json=allocate_body(), headers=headers).status_code == 200
    assert keyed_client.get("/models", headers=headers).status_code == 200


def test_probes_and_metrics_stay_open(keyed_client):
    """/healthz, /readyz and /metrics need no key (orchestrators and scrapers call them)."""
    for path in ("/healthz", "/readyz", "/metrics"):
        assert keyed_client.get(path).status_code == 200


def test_auth_is_checked_before_validation(keyed_client):
    """An unauthenticated invalid request learns nothing about validation: 401, not 422."""
    response = keyed_client.post("/allocate", json={"robots": "nonsense"})
    assert_problem(response, 401, "unauthorized")


def test_keys_are_compared_in_constant_time(keyed_client, monkeypatch):
    """The comparison goes through secrets.compare_digest, with the configured key."""
    calls = []
    real = secrets.compare_digest

    def spy(a, b):
        calls.append((a, b))
        return real(a, b)

    monkeypatch.setattr(secrets, "compare_digest", spy)
    keyed_client.get("/models", headers={"Authorization": "Bearer guess"})
    assert calls == [(b"guess", KEY.encode())]


def test_without_a_configured_key_everything_is_open(client):
    """No GNPN_API_KEY: no Authorization header is needed."""
    assert client.get("/models").status_code == 200
    assert client.post("/allocate", json=allocate_body()).status_code == 200
