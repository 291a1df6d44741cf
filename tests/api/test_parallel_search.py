"""The served search on idle cores: GNPN_SEARCH_WORKERS helpers, tied to the solve pool."""

from concurrent.futures import wait

from service.api.mapping import to_problem
from service.api.schemas import AllocateRequest
from service.api.settings import ApiSettings
from service.api.solve_service import search_workers

from .helpers import allocate_body, assert_valid_answer


def test_helpers_default_to_the_cores_the_solve_pool_leaves_idle(model_dir):
    """By default a helper per core the solve pool leaves idle; GNPN_SEARCH_WORKERS pins it."""
    assert search_workers(ApiSettings(model_path=model_dir, solve_concurrency=4)) == 3
    assert search_workers(ApiSettings(model_path=model_dir, solve_concurrency=1)) == 0
    pinned = ApiSettings(model_path=model_dir, solve_concurrency=4, search_workers=0)
    assert search_workers(pinned) == 0


def test_a_lone_time_limited_request_runs_a_helper(make_client):
    """A time-limited request on an idle machine hands its problem to one helper, which
    answers with a valid plan; the fast path runs none. Whether the helper's answer is in by
    the deadline (and the request's overrun) is timing, so it is counted, not required:
    `gnpn bench --search-workers 1` measures it."""
    with make_client(search_workers=1, solve_concurrency=2) as client:
        solver = client.app.state.solve_service._solver
        assert solver.refiner.workers.size == 1 and solver.cores.cores == 2
        pool, submitted = solver.refiner.workers, []
        submit = pool.submit

        def recording_submit(*arguments):
            submitted.append(submit(*arguments))
            return submitted[-1]

        pool.submit = recording_submit
        # 3 s: the search (and so the helper) needs at least MIN_WORKER_BUDGET_S left after
        # the fast path, which a loaded machine can stretch past a few hundred ms
        body = allocate_body(num_tasks=60, num_robots=5, seed=4, time_limit_ms=3000)
        response = client.post("/allocate", json=body)
        assert response.status_code == 200, response.text
        assert_valid_answer(body, response.json())
        assert len(submitted) == 1
        assert not wait(submitted, timeout=120).not_done  # only a hang takes this long
        submitted[0].result().solution.validate(to_problem(AllocateRequest.model_validate(body)))
        fast = client.post("/allocate", json={**body, "options": {"time_limit_ms": 0}})
        assert fast.status_code == 200
        assert len(submitted) == 1  # the fast path runs no helper
        metrics = client.get("/metrics").text
        kept = _counter(metrics, 'gnpn_search_helper_answers_total{kept="true"}')
        dropped = _counter(metrics, 'gnpn_search_helper_answers_total{kept="false"}')
        assert kept + dropped in (0, 1)  # one helper at most, for the time-limited request


def _counter(metrics: str, name: str) -> float:
    lines = [line for line in metrics.splitlines() if line.startswith(name)]
    return float(lines[0].split()[-1]) if lines else 0.0
