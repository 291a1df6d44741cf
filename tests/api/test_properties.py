"""Property: any valid request gets a valid answer (hypothesis, bounded examples)."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.api import create_app
from service.api.settings import ApiSettings

from .helpers import TestClient, assert_valid_answer


@pytest.fixture(scope="module")
def module_client(model_dir):
    settings_ = ApiSettings(model_path=model_dir, isolate_routing=False, max_time_limit_ms=50)
    with TestClient(create_app(settings_)) as client:
        yield client


def coordinates(scale):
    return st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False).map(lambda v: v * scale)


@st.composite
def valid_requests(draw):
    scale = draw(st.sampled_from([1e-6, 1.0, 1e3, 1e9]))
    point = st.lists(coordinates(scale), min_size=2, max_size=2)
    # Few distinct points, so coincident tasks and depots are common.
    pool = draw(st.lists(point, min_size=1, max_size=12))
    pick = st.one_of(st.sampled_from(pool), point)
    num_robots = draw(st.integers(1, 6))
    num_tasks = draw(st.integers(0, 40))
    ids = draw(
        st.lists(
            st.text(min_size=1, max_size=20), min_size=num_tasks, max_size=num_tasks, unique=True
        )
    )
    return {
        "robots": [{"id": f"robot-{j}", "depot": draw(pick)} for j in range(num_robots)],
        "tasks": [{"id": ids[i], "location": draw(pick)} for i in range(num_tasks)],
        "objective": {"makespan_weight": draw(st.floats(0.0, 1.0))},
        "options": {
            "time_limit_ms": draw(st.sampled_from([0, 0, 20])),
            "seed": draw(st.integers(0, 2**32 - 1)),
            "samples": draw(st.integers(0, 3)),
            "max_iterations": draw(st.one_of(st.none(), st.integers(0, 20))),
        },
    }


@settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(body=valid_requests())
def test_any_valid_request_gets_a_valid_answer(module_client, body):
    """Every task exactly once, routes in request order, lengths and summary consistent."""
    response = module_client.post("/allocate", json=body)
    assert response.status_code == 200, response.text
    assert_valid_answer(body, response.json())
