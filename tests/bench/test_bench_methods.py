"""Tests of the benchmark's method keys: parsing, time limits and labels."""

import pytest

from service.bench.instances import catalogue
from service.bench.methods import (
    DEFAULT_METHODS,
    MethodContext,
    build_methods,
    parse_method,
    parse_methods,
)


def test_allocator_keys_parse_samples_and_refine():
    """-bestK sets the samples, -refine the set's budget, -refineMS a fixed limit."""
    best = parse_method("gnpn-best16")
    assert (best.family, best.samples, best.refine) == ("gnpn", 16, False)
    budget = parse_method("gnpn-refine")
    assert budget.refine and budget.fixed_ms is None
    fixed = parse_method("baseline-best4-refine300")
    assert (fixed.family, fixed.samples, fixed.refine, fixed.fixed_ms) == ("baseline", 4, True, 300)


def test_ortools_keys_scale_the_budget():
    """ortools runs at T, ortools-10x at 10 T, ortoolsMS at a fixed limit."""
    small, large = catalogue()["uniform-50x5"], catalogue()["uniform-1000x10"]
    assert parse_method("ortools").time_limit_ms(small) == 1000
    assert parse_method("ortools-10x").time_limit_ms(large) == 100_000
    assert parse_method("ortools250").time_limit_ms(large) == 250
    assert parse_method("gnpn").time_limit_ms(large) == 0
    assert parse_method("gnpn-refine").time_limit_ms(large) == 10_000


def test_a_solution_limit_replaces_the_time_limit_of_every_ortools_row():
    """--ortools-solution-limit N: each OR-Tools row runs N solutions with no time limit (the
    same answers on any machine), says so in its label; the other rows keep their budgets."""
    pytest.importorskip("ortools")
    small = catalogue()["uniform-50x5"]
    context = MethodContext(None, ortools_solution_limit=7)
    methods, _ = build_methods(parse_methods("ortools,ortools-10x,sweep"), context)
    by_key = {m.key: m for m in methods}
    for key in ("ortools", "ortools-10x"):
        assert by_key[key].spec.solution_limit == 7
        assert by_key[key].time_limit_ms(small) == 0
        assert by_key[key].label(small) == "OR-Tools (7 solutions)"
    assert by_key["sweep"].spec.solution_limit is None
    problem = small.problems()[0]
    first, again = (by_key["ortools"].run(problem, small) for _ in range(2))
    assert first.solution is not None and first.solution == again.solution
    assert parse_method("ortools").time_limit_ms(small) == 1000  # by time unless asked


def test_labels_name_what_the_row_did():
    """Labels spell out greedy, samples, the refine limit and OR-Tools' limit."""
    assert parse_method("gnpn").label() == "gnPN greedy"
    assert parse_method("gnpn-best16").label() == "gnPN, best of greedy + 16 samples"
    assert parse_method("gnpn-refine").label(1000) == "gnPN + refine (1 s)"
    assert parse_method("ortools-10x").label() == "OR-Tools (10×T)"
    assert parse_method("untrained").label().startswith("untrained gnPN (random weights)")
    assert parse_method("gnpn-plain").label() == "gnPN greedy, sector cut alone (no arbiter)"


def test_the_plain_row_serves_the_shipped_network_without_its_arbiter():
    """``gnpn-plain`` runs the shipped network with the arbiter off: on a (50, 5) instance
    where the arbiter picks the rounds' allocation, its answer is the plain sector cut."""
    import numpy as np
    import torch

    from service.core import instance_set
    from service.core.normalize import normalize
    from service.policy.decoding import decode_greedy
    from service.policy.features import build_batch

    [plain_method] = build_methods(parse_methods("gnpn-plain"), MethodContext(None))[0]
    plain = plain_method.solver.allocator
    served = build_methods(parse_methods("gnpn"), MethodContext(None))[0][0].solver.allocator
    assert not plain.arbitrates(instance_set(50, 5, 1, 0)[0])
    differs = 0
    for problem in instance_set(50, 5, 8, 61):
        graph = normalize(problem)
        with torch.inference_mode():
            out = plain.network(build_batch([graph], plain.network.config.neighbours))
        [cut] = decode_greedy(out.log_probs, out.log_charge, [graph])
        np.testing.assert_array_equal(plain.propose(problem, 0, 0)[0], cut)
        differs += not np.array_equal(served.propose(problem, 0, 0)[0], cut)
    assert differs >= 1


@pytest.mark.parametrize("key", ["gnpn-fast", "ortools-x", "lkh", "sweep-refine-best2"])
def test_unknown_keys_are_refused(key):
    """A typo in --methods is an error, not a silently missing row."""
    with pytest.raises(ValueError, match="unknown method"):
        parse_method(key)


def test_default_methods_parse_and_deduplicate():
    """Every default key parses, and a repeated key yields one row."""
    assert [s.key for s in parse_methods(None)] == list(DEFAULT_METHODS)
    assert [s.key for s in parse_methods("sweep, sweep,ortools")] == ["sweep", "ortools"]


def test_model_methods_are_skipped_with_the_reason(tmp_path):
    """Without a checkpoint the gnPN rows are skipped and say why; the others still run."""
    specs = parse_methods("gnpn,untrained,sweep")
    methods, skipped = build_methods(specs, MethodContext(model_path=tmp_path / "missing"))
    assert [m.key for m in methods] == ["sweep"]
    assert {key for key, _ in skipped} == {"gnpn", "untrained"}
    assert all("missing" in reason or "not available" in reason for _, reason in skipped)
