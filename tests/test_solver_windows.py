"""The solver on random windows, shifts and committed tasks: every answer keeps every window
and shift (independent validator), committed tasks stay first in order, left-out tasks carry
a window code when no robot could serve them alone, and a refined answer is no worse."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.bench.validator import check
from service.core import Problem, random_problem
from service.core.constraints import Constraints
from service.core.feasibility import UnassignedCode, solo_feasible
from service.factory import build_solver
from service.solver import SolveOptions

SOLVER = build_solver("sweep")


def _windowed(seed: int, n: int, m: int, width: float, multi: bool) -> Problem:
    rng = np.random.default_rng(seed)
    plain = random_problem(rng, n, m)
    windows = []
    for _ in range(n):
        if rng.random() < 0.2:
            windows.append([])
            continue
        low = float(rng.uniform(0.0, 3.0))
        row = [[low, low + width]]
        if multi and rng.random() < 0.5:
            row.append([low + width + 0.5, low + 2 * width + 1.0])
        windows.append(row)
    shift = [[float(rng.uniform(0, 0.3)), float(rng.uniform(3.0, 6.0))] for _ in range(m)]
    rules = Constraints(
        m,
        n,
        time_windows=windows,
        shift=shift,
        service_time=rng.uniform(0, 0.05, n),
        speed=rng.uniform(0.8, 1.5, m),
    )
    return plain.with_constraints(rules)


def _verify(problem, result):
    verdict = check(
        problem,
        result.solution,
        lengths=result.lengths,
        durations=result.durations,
        arrival_times=result.arrival_times,
        start_times=result.start_times,
        end_times=result.end_times,
        service_starts=result.service_starts,
    )
    assert verdict.passed, verdict.violations
    assert result.makespan == max(result.end_times)
    feasible = solo_feasible(problem)
    for entry in result.unassigned:
        if not feasible[entry.task].any():
            assert entry.code in (UnassignedCode.TIME_WINDOW, UnassignedCode.SHIFT_ENDED)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(0, 10_000),
    st.integers(3, 30),
    st.integers(1, 4),
    st.floats(0.2, 3.0),
    st.booleans(),
)
def test_fast_path_answers_keep_every_window(seed, n, m, width, multi):
    """Random windows (one or two per task), shifts, speeds and service times: the fast
    path's answer passes the independent validator."""
    problem = _windowed(seed, n, m, width, multi)
    _verify(problem, SOLVER.solve(problem, SolveOptions()))


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10_000), st.booleans())
def test_committed_tasks_stay_first_and_refinement_is_no_worse(seed, multi):
    """Two committed tasks on robot 0 and one on robot 1 stay first, in order, through the
    fast path and a refinement of fixed iterations, which ranks no worse."""
    problem = _windowed(seed, 20, 3, 2.5, multi)
    # the committed tasks always open and the shifts open-ended: every chain can be driven
    rules = problem.constraints
    windows = [[] if task in (1, 3, 7) else row for task, row in enumerate(rules.window_lists())]
    shift = np.column_stack([rules.shift[:, 0], np.full(3, np.inf)])
    problem = problem.with_constraints(rules.replaced(time_windows=windows, shift=shift))
    committed = ((3, 1), (7,), ())
    fast = SOLVER.solve(problem, SolveOptions(committed=committed))
    refined = SOLVER.solve(
        problem, SolveOptions(committed=committed, time_limit_ms=300_000, max_iterations=15)
    )
    for result in (fast, refined):
        _verify(problem, result)
        assert result.solution.routes[0][:2] == (3, 1)
        assert result.solution.routes[1][:1] == (7,)
    assert (len(refined.unassigned), refined.objective) <= (
        len(fast.unassigned),
        fast.objective + 1e-9,
    )
