"""GNPN_COMPANION: by default the sweep / nearest depot and the insertion construction compete
with the policy on fleet requests; false serves the policy's (repaired) proposal alone, and
the answer's model.allocated_by says whose proposal was served."""

import pytest

from .helpers import allocate_body


def _open_tour_body(seed: int) -> dict:
    body = allocate_body(40, 4, seed=seed)
    for robot in body["robots"]:
        robot["open_tour"] = True
    return body


def _skills_body(seed: int) -> dict:
    body = allocate_body(30, 3, seed=seed)
    body["robots"][0]["skills"] = ["lift"]
    for task in body["tasks"][::5]:
        task["skills"] = ["lift"]
    return body


@pytest.mark.parametrize("make_body", [_open_tour_body, _skills_body])
def test_without_the_companion_the_policy_alone_is_served(make_client, make_body):
    """Companion off: every answer is the policy's (allocated_by = its name) and serves every
    task; companion on (default): each answer is at least as good on the objective, since the
    policy's proposal is still among those ranked, and says which one won."""
    bodies = [make_body(seed) for seed in range(4)]
    with make_client(companion=False) as alone:
        alone_answers = [alone.post("/allocate", json=b).json() for b in bodies]
    with make_client() as served:
        served_answers = [served.post("/allocate", json=b).json() for b in bodies]
    for body, lone, full in zip(bodies, alone_answers, served_answers, strict=True):
        assert lone["model"]["allocated_by"] == lone["model"]["name"] == "gnpn"
        assert lone["unassigned"] == [] and full["unassigned"] == []
        assert full["model"]["allocated_by"] in {"gnpn", "baseline", "insertion"}
        assert full["summary"]["objective"] <= lone["summary"]["objective"] * (1 + 1e-9)
        served_ids = sorted(t for r in lone["routes"] for t in r["task_ids"])
        assert served_ids == sorted(t["id"] for t in body["tasks"])
    # the random-weight test model loses to the companions somewhere: the setting matters
    assert any(a["model"]["allocated_by"] != "gnpn" for a in served_answers)


def test_the_setting_reads_from_the_environment(monkeypatch):
    """GNPN_COMPANION=false is read as the setting (default true)."""
    from service.api.settings import load_settings

    assert load_settings().companion is True
    monkeypatch.setenv("GNPN_COMPANION", "false")
    assert load_settings().companion is False
