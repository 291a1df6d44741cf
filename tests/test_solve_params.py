"""SolveParams: the search and LKH parameters composed, loaded from TOML and wired into solves."""

import numpy as np
import pytest

from service.core import InvalidParameterError, random_problem
from service.factory import build_solver
from service.search import SearchParams
from service.solve_params import SolveParams
from service.solver import SolveOptions


def test_toml_file_sets_both_components(tmp_path):
    """A TOML file's [search] and [lkh] tables set those fields; the rest keep defaults."""
    path = tmp_path / "params.toml"
    path.write_text("[search]\nneighbours = 6\nblink = 0.0\n\n[lkh]\nmax_trials = 3\n")
    params = SolveParams.from_toml(path)
    assert params.search == SearchParams(neighbours=6, blink=0.0)
    assert params.lkh.max_trials == 3 and params.lkh.runs == 1
    assert SolveParams.from_dict(params.to_dict()) == params


@pytest.mark.parametrize(
    "text, match",
    [
        ("[serach]\nneighbours = 6\n", "serach"),
        ("[search]\nneighbours = 0\n", "neighbours"),
        ("[lkh]\nmax_trails = 3\n", "max_trails"),
        ("[lkh]\nname = 'x'\n", "name"),
        ("[search\n", "cannot read"),
    ],
)
def test_bad_files_are_refused_at_load(tmp_path, text, match):
    """Typos, bad values and broken TOML fail when the file is loaded, naming the problem."""
    path = tmp_path / "params.toml"
    path.write_text(text)
    with pytest.raises(InvalidParameterError, match=match):
        SolveParams.from_toml(path)


def test_params_reach_the_solver():
    """build_solver passes the search parameters to the refiner and LKH's to the tour solver."""
    params = SolveParams.from_dict({"search": {"neighbours": 4}, "lkh": {"max_trials": 2}})
    solver = build_solver("sweep", params=params)
    assert solver.refiner is not None and solver.refiner.params.neighbours == 4  # type: ignore[attr-defined]
    assert solver.tour_solver.max_trials == 2  # type: ignore[attr-defined]
    problem = random_problem(np.random.default_rng(3), 30, 3)
    # a time limit never reached: the five iterations end the search on any machine
    result = solver.solve(problem, SolveOptions(time_limit_ms=300_000, max_iterations=5))
    assert result.search_stats is not None and result.search_stats.iterations == 5
    result.solution.validate(problem)
