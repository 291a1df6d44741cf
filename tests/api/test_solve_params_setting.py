"""GNPN_SOLVE_PARAMS: the served solver runs with the file's search and LKH parameters."""

import pytest

from service.api.solve_service import load_default_solver
from service.core import InvalidParameterError


def test_setting_reaches_the_served_solver(make_settings, tmp_path):
    """The loaded pipeline's refiner and LKH carry the TOML file's values."""
    path = tmp_path / "params.toml"
    path.write_text("[search]\nneighbours = 7\nmax_starts = 2\n[lkh]\nmax_trials = 4\n")
    solver = load_default_solver(make_settings(solve_params=path, isolate_routing=False))
    assert solver.refiner.params.neighbours == 7 and solver.refiner.params.max_starts == 2
    assert solver.tour_solver.max_trials == 4


def test_unset_setting_means_the_defaults(make_settings):
    """Without the setting, the benchmarked defaults are served."""
    solver = load_default_solver(make_settings(isolate_routing=False))
    assert solver.refiner.params.neighbours == 10 and solver.tour_solver.max_trials == 5


def test_bad_file_keeps_the_model_from_loading(make_settings, tmp_path):
    """A typo in the file is an error at load time (the service then stays not ready)."""
    path = tmp_path / "params.toml"
    path.write_text("[search]\nneighbors = 7\n")
    with pytest.raises(InvalidParameterError, match="neighbors"):
        load_default_solver(make_settings(solve_params=path, isolate_routing=False))
