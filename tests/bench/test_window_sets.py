"""Window families keep their reference plan feasible, and OR-Tools' time dimension only
returns plans that keep every window and shift (independent validator)."""

import numpy as np
import pytest

from service.bench.ortools_mtsp import solve_ortools
from service.bench.validator import check
from service.bench.window_sets import FAMILIES, windowed
from service.core import random_problem
from service.routing.numpy_tsp import TwoOptSolver


@pytest.mark.parametrize("family", FAMILIES)
def test_reference_plan_keeps_every_window(family):
    """The plan the windows were drawn around passes the validator, every task served, and
    the family's windows are what it says (narrow: 10 % of the horizon)."""
    plain = random_problem(np.random.default_rng(4), 30, 3)
    instance = windowed(plain, family, TwoOptSolver(), seed=1)
    verdict = check(instance.problem, instance.reference, require_all=True)
    assert verdict.passed, verdict.violations
    rules = instance.problem.constraints
    assert rules.has_windows
    assert rules.has_shifts == (family in ("shifts", "mixed"))
    if family == "mixed":
        assert rules.service_time.any() and len(set(rules.speed.tolist())) > 1
    horizon = float(max(s.end_time for s in instance.reference.schedules(instance.problem)))
    widths = rules.time_windows[:, 0, 1] - rules.time_windows[:, 0, 0]
    share = {"narrow": 0.1, "mixed": 0.1}.get(family, 0.4)
    assert widths.max() <= share * horizon * 1.5


@pytest.mark.parametrize("family", ["narrow", "mixed"])
def test_ortools_time_dimension_answers_are_valid(family):
    """OR-Tools with windows as cumul ranges and waiting as slack: whatever it returns
    within a short limit keeps every window and shift."""
    plain = random_problem(np.random.default_rng(7), 25, 3)
    instance = windowed(plain, family, TwoOptSolver(), seed=2)
    outcome = solve_ortools(instance.problem, 300)
    assert outcome.solution is not None
    verdict = check(instance.problem, outcome.solution)
    assert verdict.passed, verdict.violations
