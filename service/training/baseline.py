"""The REINFORCE baseline of Algorithm 1: a bootstrapped greedy copy of the policy.

Not to be confused with the non-learned allocators in ``service.heuristics``: this is the
*REINFORCE* baseline ``b`` of eq. 28, a frozen copy of the policy whose greedy allocation of
each training instance is the reference its samples are compared with. It is replaced by
the current model only when that is better on a fixed evaluation set by a one-sided paired
t-test (Kool et al.'s rollout baseline, lines 13-15 of Algorithm 1).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from ..core.normalize import NormalizedGraph
from ..core.problem import Problem
from ..policy.decoding import decode_greedy, fleet_estimates
from ..policy.features import GraphBatch, build_batch
from ..policy.network import PolicyNetwork

#: The cost of every evaluation instance under a network's greedy allocation.
Evaluate = Callable[[PolicyNetwork], np.ndarray]


def split_by_instance(values: torch.Tensor, graphs: list[NormalizedGraph]) -> list[torch.Tensor]:
    """Cut a (..., T) tensor of per-task values into one block per instance."""
    sizes = [g.num_tasks for g in graphs]
    return list(torch.split(values, sizes, dim=-1))


def greedy_allocations(
    network: PolicyNetwork,
    graphs: list[NormalizedGraph],
    batch: GraphBatch | None = None,
    problems: Sequence[Problem] | None = None,
) -> list[np.ndarray]:
    """Greedy allocation of every instance; pass ``batch`` when it is already built, and the
    ``problems`` the graphs come from to decode their fleets as served (``decode_greedy``'s
    ``fleets``, without the arbiter)."""
    batch = batch if batch is not None else build_batch(graphs, network.config.neighbours)
    with torch.inference_mode():
        outputs = network(batch)
    masks = split_by_instance(batch.task_allowed.T, graphs)
    allowed = [mask.T[:, : g.num_robots].numpy() for mask, g in zip(masks, graphs)]
    fleets = None if problems is None else fleet_estimates(problems)
    return decode_greedy(
        outputs.log_probs, outputs.log_charge, graphs, allowed=allowed, fleets=fleets
    )


def paired_one_sided_p(candidate: np.ndarray, baseline: np.ndarray) -> float:
    """p-value that the candidate's mean cost is not lower than the baseline's (paired t).

    Normal approximation of Student's t, fine for the >= 30 evaluation instances used here.
    """
    diff = np.asarray(candidate) - np.asarray(baseline)
    spread = diff.std(ddof=1)
    if spread == 0.0:
        return 0.0 if diff.mean() < 0 else 1.0
    t = diff.mean() / (spread / math.sqrt(len(diff)))
    return 0.5 * math.erfc(-t / math.sqrt(2.0))


class BootstrappedBaseline:
    """A frozen copy of the policy and its (cached) evaluation costs."""

    def __init__(self, network: PolicyNetwork, evaluate: Evaluate, significance: float) -> None:
        self.network = copy.deepcopy(network).eval()
        self._evaluate = evaluate
        self.significance = significance
        self.costs: np.ndarray | None = None  # evaluation costs of ``network``, once computed
        self.replacements = 0

    def reset_to(self, network: PolicyNetwork) -> None:
        """Start over from ``network`` (line 1, after the imitation warm start)."""
        self.network.load_state_dict(network.state_dict())
        self.costs = None

    def evaluation_costs(self) -> np.ndarray:
        if self.costs is None:
            self.costs = self._evaluate(self.network)
        return self.costs

    def allocations(
        self,
        graphs: list[NormalizedGraph],
        batch: GraphBatch,
        problems: Sequence[Problem] | None = None,
    ) -> list[np.ndarray]:
        """Its greedy allocation of each instance: ``b`` of eq. 28."""
        return greedy_allocations(self.network, graphs, batch, problems)

    def maybe_replace(self, candidate: PolicyNetwork) -> dict[str, Any]:
        """Lines 13-15: take ``candidate`` if it is significantly better on the evaluation set."""
        current = self._evaluate(candidate)
        reference = self.evaluation_costs()
        p = paired_one_sided_p(current, reference)
        replaced = bool(current.mean() < reference.mean() and p < self.significance)
        if replaced:
            self.network.load_state_dict(candidate.state_dict())
            self.costs = current
            self.replacements += 1
        assert self.costs is not None
        return {
            "eval_cost": float(current.mean()),
            "eval_baseline_cost": float(self.costs.mean()),
            "p_value": p,
            "baseline_replaced": replaced,
        }

    def better_of(self, candidate: PolicyNetwork) -> PolicyNetwork:
        """``candidate`` or the baseline network, whichever is better on the evaluation set.

        The baseline is only replaced on a significant win, so a current model that is better
        but not yet significantly so would otherwise be thrown away at the end of a run.
        """
        current = self._evaluate(candidate)
        return candidate if current.mean() < self.evaluation_costs().mean() else self.network
