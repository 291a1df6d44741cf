"""Imitation matched over interchangeable robots: renaming within a shared depot only."""

import numpy as np
import pytest
import torch

from service.core import instance_set
from service.core.normalize import normalize
from service.policy.features import build_batch
from service.training.imitation import depot_groups, matched_labels, matched_loss


def _confident(labels: np.ndarray, robots: int) -> torch.Tensor:
    """Log-probabilities that put 0.9 on ``labels`` and share the rest."""
    probs = np.full((len(labels), robots), 0.1 / (robots - 1))
    probs[np.arange(len(labels)), labels] = 0.9
    return torch.from_numpy(np.log(probs)).float()


def test_a_renamed_teacher_at_a_shared_depot_is_matched_back_to_the_prediction():
    """The teacher's robots 0-3 renamed: matching recovers the predicted names, so the loss
    equals the loss against the prediction itself."""
    problem = instance_set(40, 4, 1, 12)[0]
    batch = build_batch([normalize(problem)], 10)
    predicted = np.random.default_rng(0).integers(0, 4, 40)
    log_probs = _confident(predicted, 4)
    renamed = np.array([2, 0, 3, 1])[predicted]
    np.testing.assert_array_equal(matched_labels(log_probs, renamed, batch), predicted)
    loss, accuracy = matched_loss([log_probs], renamed, batch)
    expected = torch.nn.functional.nll_loss(log_probs, torch.from_numpy(predicted))
    assert float(loss) == float(expected) and accuracy == [1.0]


def test_robots_with_their_own_depots_are_never_renamed():
    """One depot per robot: no two robots are interchangeable, the labels stay as given."""
    problem = instance_set(30, 3, 1, 5, fleet="multi")[0]
    batch = build_batch([normalize(problem)], 10)
    assert sorted(g.tolist() for g in depot_groups(batch, 0)) == [[0], [1], [2]]
    labels = np.random.default_rng(1).integers(0, 3, 30)
    log_probs = _confident((labels + 1) % 3, 3)  # the prediction disagrees everywhere
    np.testing.assert_array_equal(matched_labels(log_probs, labels, batch), labels)


def test_a_mixed_fleet_is_matched_within_its_shared_depot_only():
    """Robots at the shared depot swap to fit the prediction; the lone-depot robots keep theirs,
    instance by instance in a batch."""
    problems = instance_set(50, 5, 2, 3, fleet="mixed")
    batch = build_batch([normalize(p) for p in problems], 10)
    rng = np.random.default_rng(2)
    predicted = rng.integers(0, 5, 100)
    expected, teacher = predicted.copy(), predicted.copy()
    for b in range(2):
        groups = depot_groups(batch, b)
        shared = next(g for g in groups if len(g) > 1)
        assert sum(len(g) for g in groups) == 5 and len(shared) == 3
        block = slice(50 * b, 50 * (b + 1))
        rename = dict(zip(shared.tolist(), np.roll(shared, 1).tolist()))
        teacher[block] = [rename.get(int(r), int(r)) for r in predicted[block]]
    matched = matched_labels(_confident(predicted, 5), teacher, batch)
    np.testing.assert_array_equal(matched, expected)


def test_the_charge_loss_and_its_sector_cut_readout():
    """Loss: mean squared error of the centred log-charges. Readout: four tasks, two robots,
    target charges (1, 1, 1, 1) and prediction (3, 1, 1, 1) along the angular order: the
    cumulated shares differ by (1/4, 1/6, 1/12, 0), x 2 in sectors."""
    from service.training.imitation import charge_loss

    order = np.array([2, 0, 3, 1])
    target = np.zeros(4)
    same, error = charge_loss(torch.zeros(4), target, 0, [order], [2])
    assert float(same) == 0.0 and error < 1e-12
    predicted = torch.zeros(6)
    predicted[2 + 2] = float(np.log(3.0))  # after 2 labelled tasks; first in the order
    loss, error = charge_loss(predicted, target, 2, [order], [2])
    assert float(loss) == pytest.approx(np.log(3.0) ** 2 / 4, rel=1e-6)
    gaps = np.array([3 / 6 - 1 / 4, 4 / 6 - 2 / 4, 5 / 6 - 3 / 4, 0.0]) * 2
    assert error == pytest.approx(float(np.mean(np.abs(gaps))), rel=1e-6)


def test_centred_logs_are_taken_per_instance():
    """log of each value minus its own instance's mean log."""
    from service.training.imitation import centred_log

    values = np.array([1.0, np.e, np.e**2, 5.0, 5.0])
    np.testing.assert_allclose(centred_log(values, [3, 2]), [-1.0, 0.0, 1.0, 0.0, 0.0])


def test_a_depots_log_probability_sums_its_robots():
    """Mixed fleet: a sampled robot at the shared depot scores log(sum of p over that depot's
    robots); a lone-depot robot scores its own log p."""
    from service.training.imitation import depot_log_probs, same_depot

    problem = instance_set(20, 5, 1, 3, fleet="mixed")[0]
    batch = build_batch([normalize(problem)], 10)
    [(shared)] = [g for g in depot_groups(batch, 0) if len(g) > 1]
    lone = [g[0] for g in depot_groups(batch, 0) if len(g) == 1]
    probs = torch.softmax(torch.randn(20, 5, generator=torch.Generator().manual_seed(0)), dim=1)
    choices = torch.tensor([[int(shared[0])] * 20, [lone[0]] * 20])
    result = depot_log_probs(probs.log(), choices, batch)
    np.testing.assert_allclose(
        result[:, 0].numpy(), probs[:, shared].sum(1).log().numpy(), rtol=1e-5
    )
    np.testing.assert_allclose(result[:, 1].numpy(), probs[:, lone[0]].log().numpy(), rtol=1e-5)
    assert same_depot(batch)[0].sum() == len(shared) ** 2 + len(lone)
