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


def test_the_phases_setting_sets_how_many_cuts_the_arbiter_judges(make_settings):
    """Shipped model. GNPN_POLICY_ARBITER_PHASES=1 judges only the phase-0 cut and the rounds'
    allocation (the decoder with ``phases=1``); the default 8 judges more cuts and picks a
    different allocation on some (50, 10) maps; 0 is refused."""
    import pytest
    import torch
    from pydantic import ValidationError

    from service.core.normalize import normalize
    from service.policy.decoding import ARBITER_ROUNDS, decode_greedy
    from service.policy.features import build_batch

    shipped = {"model_path": DEFAULT_MODEL_PATH, "isolate_routing": False}
    served = load_default_solver(make_settings(**shipped)).allocator
    cheapest = load_default_solver(make_settings(**shipped, policy_arbiter_phases=1)).allocator
    assert (served.arbiter_phases, cheapest.arbiter_phases) == (8, 1)
    differs = 0
    for problem in instance_set(50, 10, 8, 67):
        graph = normalize(problem)
        with torch.inference_mode():
            out = cheapest.network(build_batch([graph], 10), ARBITER_ROUNDS)
        [expected] = decode_greedy(out.log_probs, out.log_charge, [graph], cheapest.objective, 1)
        [got] = cheapest.propose(problem, 0, 0)
        np.testing.assert_array_equal(got, expected)
        differs += not np.array_equal(served.propose(problem, 0, 0)[0], got)
    assert differs >= 1
    with pytest.raises(ValidationError):
        make_settings(**shipped, policy_arbiter_phases=0)
