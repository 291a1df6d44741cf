"""REINFORCE's noise on the log-charges: phases along the sweep, the Fourier basis, and scores
that are the gradients of the Gaussian log-densities (unbiased on a linear reward)."""

import numpy as np
import pytest
import torch

from service.core import Problem, instance_set
from service.core.normalize import normalize
from service.heuristics.allocators import angular_order
from service.training.exploration import (
    angular_basis,
    angular_noise,
    per_task_noise,
    sweep_phases,
)


def _circle(count: int, centre=(0.0, 0.0), radius=1.0, turn=0.1) -> np.ndarray:
    angles = turn + 2 * np.pi * np.arange(count) / count
    return np.asarray(centre) + radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)


def test_phases_are_ranks_in_the_angular_order_around_each_depot():
    """Eight tasks round one depot get phases 2 pi k / 8 in sweep order; with two depots each
    depot's tasks are ranked on their own (5 and 3 tasks)."""
    graph = normalize(Problem(np.zeros((2, 2)), _circle(8)))
    points = graph.canonical_points
    order = angular_order(points[graph.num_tasks], points[: graph.num_tasks])
    np.testing.assert_allclose(sweep_phases(graph)[order], 2 * np.pi * np.arange(8) / 8)

    tasks = np.concatenate([_circle(5, (0, 0), 0.2), _circle(3, (10, 0), 0.2)])
    graph = normalize(Problem(np.array([[0.0, 0.0], [10.0, 0.0]]), tasks))
    phases = sweep_phases(graph)
    np.testing.assert_allclose(np.sort(phases[:5]), 2 * np.pi * np.arange(5) / 5)
    np.testing.assert_allclose(np.sort(phases[5:]), 2 * np.pi * np.arange(3) / 3)


def test_the_basis_is_orthogonal_on_evenly_spaced_phases():
    """cos / sin of modes 1..K over 40 even phases: B^T B = (40 / 2K) I, so a task's noise has
    the amplitudes' spread whatever K is."""
    phases = 2 * np.pi * np.arange(40) / 40
    basis = angular_basis(phases, 4)
    assert basis.shape == (40, 8)
    np.testing.assert_allclose(basis.T @ basis, np.eye(8) * 40 / 8, atol=1e-12)
    np.testing.assert_allclose((basis**2).sum(axis=1), np.ones(40), atol=1e-12)


def test_the_per_task_score_is_the_gaussian_one():
    """d/d mu of the surrogate is (x - mu) / s^2 for every task and sample."""
    mean = torch.tensor([0.1, -0.2, 0.3], requires_grad=True)
    samples = per_task_noise(mean, 4, 0.25, torch.Generator().manual_seed(0))
    samples.surrogate.sum(dim=0).sum().backward()
    expected = ((samples.drawn - mean.detach()) / 0.25**2).sum(dim=0)
    torch.testing.assert_close(mean.grad, expected)


def test_angular_noise_stays_in_the_span_and_its_score_is_unbiased():
    """The drawn charges differ from the mean only along the basis; on a linear reward w.x the
    mean of reward x score converges to w projected on that span (2 x 6 modes, n = 60)."""
    graph = normalize(instance_set(60, 5, 1, 3)[0])
    mean = torch.zeros(60, dtype=torch.float64, requires_grad=True)
    count = 40000
    samples = angular_noise(mean, [graph], count, 0.2, 6, torch.Generator().manual_seed(1))
    basis = angular_basis(sweep_phases(graph), 6)
    offsets = samples.drawn.numpy()
    projector = basis @ np.linalg.pinv(basis)
    np.testing.assert_allclose(offsets @ projector.T, offsets, atol=1e-9)
    w = np.random.default_rng(0).normal(size=60)
    reward = torch.from_numpy(offsets @ w)  # (K,)
    (reward[:, None] * samples.surrogate).sum(dim=1).mean().backward()
    estimate = mean.grad.numpy()
    target = projector @ w
    assert np.linalg.norm(estimate - target) / np.linalg.norm(target) < 0.05
    assert np.linalg.norm(estimate - w) / np.linalg.norm(w) > 0.3  # really only the span


@pytest.mark.parametrize("modes", [0, 3])
def test_a_reinforce_step_with_either_noise_moves_the_sector_head(tmp_path, modes):
    """Two REINFORCE steps from a random sector-head network, per-task (0) or angular (3) noise:
    finite loss, positive costs, and the charge head's weights change."""
    import json

    from service.policy.network import PolicyConfig
    from service.training.trainer import TrainConfig, Trainer

    config = TrainConfig(
        n_min=12,
        n_max=20,
        m_min=2,
        m_max=3,
        batch_size=2,
        samples=3,
        imitation_steps=0,
        rl_steps=2,
        eval_every=50,
        eval_instances=4,
        reward_workers=1,
        fleet_weights=(1.0, 0.0, 0.0),
        charge_noise=0.2,
        charge_noise_modes=modes,
        architecture=PolicyConfig(
            hidden_dim=16, num_layers=1, neighbours=4, rounds=1, start="baseline", sector_head=True
        ),
    )
    trainer = Trainer(config, tmp_path / "run", quiet=True)
    before = {k: v.clone() for k, v in trainer.network.state_dict().items() if "charge" in k}
    assert before
    trainer.run()
    records = [json.loads(x) for x in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert [r["phase"] for r in records] == ["reinforce", "reinforce"]
    assert all(np.isfinite(r["loss"]) and r["cost"] > 0 for r in records)
    state = trainer.network.state_dict()
    assert any(not torch.equal(before[k], state[k]) for k in before)
    trainer.close()


def test_the_noise_settings_check_themselves():
    """A spread must be > 0 and the modes an int >= 0."""
    from service.core import InvalidParameterError
    from service.training.trainer import TrainConfig

    with pytest.raises(InvalidParameterError, match="charge_noise"):
        TrainConfig(charge_noise=0.0)
    with pytest.raises(InvalidParameterError, match="charge_noise_modes"):
        TrainConfig(charge_noise_modes=-1)
