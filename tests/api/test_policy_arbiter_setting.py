"""GNPN_POLICY_ARBITER: the served policy decodes with the arbiter by default, without it when
the setting is false."""

import numpy as np

from service.api.solve_service import load_default_solver
from service.core import instance_set
from service.factory import DEFAULT_MODEL_PATH


def test_the_setting_switches_the_served_decoders_arbiter(make_settings):
    """Shipped model. Default: the served policy arbitrates at (50, 5); false: it serves the
    sector cut alone (the benchmark's ``gnpn-plain`` answer), which differs on some maps."""
    shipped = {"model_path": DEFAULT_MODEL_PATH, "isolate_routing": False}
    served = load_default_solver(make_settings(**shipped)).allocator
    plain = load_default_solver(make_settings(**shipped, policy_arbiter=False))
    plain_policy = plain.allocator
    problems = instance_set(50, 5, 8, 61)
    assert served.arbitrates(problems[0]) and not plain_policy.arbitrates(problems[0])
    reference = served.without_arbiter()
    differs = 0
    for problem in problems:
        cut = plain_policy.propose(problem, 0, 0)[0]
        np.testing.assert_array_equal(cut, reference.propose(problem, 0, 0)[0])
        differs += not np.array_equal(served.propose(problem, 0, 0)[0], cut)
    assert differs >= 1
