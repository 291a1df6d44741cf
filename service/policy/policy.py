"""GnpnPolicy: the trained network as an Allocator (service.solver protocol)."""

from __future__ import annotations

import numpy as np
import torch

from ..core.normalize import normalize
from ..core.problem import Problem
from .decoding import greedy, sample
from .features import build_batch
from .network import PolicyNetwork


class GnpnPolicy:
    """Greedy allocation first, then up to ``samples`` distinct sampled allocations."""

    def __init__(
        self, network: PolicyNetwork, card: dict, threads: int | None = None, name: str = "gnpn"
    ) -> None:
        self.network = network.eval()
        self.card = card
        self.name = name
        self.version = str(card.get("version", "unknown"))
        self.sha256 = str(card.get("weights_sha256", ""))
        if threads is not None:
            # Process-wide in torch; set explicitly so that a server's workers do not each
            # start one thread per core and thrash.
            torch.set_num_threads(threads)

    def log_probs(self, problem: Problem) -> torch.Tensor:
        batch = build_batch([normalize(problem)], self.network.config.neighbours)
        with torch.inference_mode():
            return self.network(batch)[:, : problem.num_robots]

    def propose(self, problem: Problem, samples: int, seed: int) -> list[np.ndarray]:
        log_probs = self.log_probs(problem)
        proposals = [greedy(log_probs).numpy()]
        if samples > 0 and problem.num_tasks > 0:
            generator = torch.Generator().manual_seed(int(seed))
            drawn = sample(log_probs, samples, generator).numpy()
            # Distinct allocations only: a repeated one would cost routing time for nothing.
            seen = {proposals[0].tobytes()}
            for row in drawn:  # keep the draw order (deterministic), drop repeats
                if row.tobytes() not in seen:
                    seen.add(row.tobytes())
                    proposals.append(row)
        return proposals
