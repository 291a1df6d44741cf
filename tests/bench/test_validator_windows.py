"""The independent validator times routes from the raw windows and shifts: it agrees with the
core's schedules on good plans and flags missed windows, late ends and wrong claims."""

import numpy as np

from service.bench.validator import check
from service.core import Objective, Problem, Solution
from service.core.constraints import Constraints
from service.search.repair import construct


def _line() -> Problem:
    rules = Constraints(
        1,
        2,
        time_windows=[[[5.0, 6.0]], [[1.0, 2.0], [7.0, 9.0]]],
        service_time=[0.5, 0.5],
        shift=[[0.0, 10.0]],
    )
    return Problem([[0.0, 0.0]], [[1.0, 0.0], [2.0, 0.0]], constraints=rules)


def test_by_hand_schedule_passes_and_is_recomputed():
    """Leaving at 4.5: served at 5.5 and 7.0, home at 9.5, within the shift."""
    problem = _line()
    verdict = check(
        problem,
        Solution.from_lists([[0, 1]]),
        start_times=[4.5],
        end_times=[9.5],
        service_starts=[[5.5, 7.0]],
        arrival_times=[[5.5, 7.0]],
        durations=[5.0],
    )
    assert verdict.passed, verdict.violations
    assert verdict.measured is not None and verdict.measured.makespan == 9.5


def test_missed_window_late_end_and_wrong_claims_are_flagged():
    """Leaving at 6 misses task 0's window; a start before the shift, a shift that ends too
    early and a wrong claimed end are each reported."""
    problem = _line()
    late_start = check(problem, Solution.from_lists([[0, 1]]), start_times=[6.0])
    assert any("after its windows" in v for v in late_start.violations)
    tight = Problem(
        [[0.0, 0.0]],
        [[1.0, 0.0], [2.0, 0.0]],
        constraints=problem.constraints.replaced(shift=[[1.0, 9.0]]),
    )
    found = check(
        tight, Solution.from_lists([[0, 1]]), start_times=[0.5], end_times=[9.0]
    ).violations
    assert any("before its shift starts" in v for v in found)
    assert any("after its shift ends" in v for v in found)
    assert any("claimed end" in v for v in found)


def test_validator_agrees_with_core_schedules_on_random_windowed_plans():
    """Constructed plans on random windows: the validator's recomputation from raw data and
    the core's schedules agree on every time, and no rule is broken."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        n, m = 30, 3
        windows = []
        for _ in range(n):
            a = float(rng.random() * 4)
            windows.append(
                [[a, a + 0.5], [a + 1.0, a + 2.0]] if rng.random() < 0.5 else [[a, a + 1.5]]
            )
        rules = Constraints(
            m,
            n,
            time_windows=windows,
            service_time=rng.random(n) * 0.1,
            shift=[[0.2 * j, 9.0] for j in range(m)],
            speed=rng.random(m) + 0.5,
        )
        problem = Problem(rng.random((m, 2)), rng.random((n, 2)), constraints=rules)
        solution = construct(problem, Objective(0.9))
        schedules = solution.schedules(problem)
        verdict = check(
            problem,
            solution,
            start_times=[s.start_time for s in schedules],
            end_times=[s.end_time for s in schedules],
            service_starts=[list(s.service_starts) for s in schedules],
            arrival_times=[list(s.arrivals) for s in schedules],
            durations=[s.duration for s in schedules],
        )
        assert verdict.passed, verdict.violations
