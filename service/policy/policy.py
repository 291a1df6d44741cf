"""GnpnPolicy: the trained network as an Allocator (service.solver protocol)."""

from __future__ import annotations

import numpy as np
import torch

from ..core.normalize import NormalizedGraph, normalize
from ..core.objective import Objective
from ..core.problem import Problem
from .decoding import (
    ARBITER_MAX_TASKS,
    ARBITER_PHASES,
    ARBITER_ROUNDS,
    LARGE_BALANCING_ROUNDS,
    FleetDecoding,
    compatible,
    decode_greedy,
    fleet_cut,
    fleet_estimates,
    noisy_log_charge,
    sample,
)
from .features import GraphBatch, build_batch
from .fleet import LOAD_COLUMNS, skill_mask
from .loads import capacity_fit, needs_fitting
from .network import PAPER_INPUT_DIM, PolicyNetwork, PolicyOutputs, reads_columns


def reads_fleet(batch: GraphBatch) -> bool:
    """The batch carries something of a fleet: a fleet column or a leg term is not zero
    (on the paper's problem every one is, and the blind reading would repeat the greedy)."""
    fleet = batch.features[:, PAPER_INPUT_DIM:]
    return bool(fleet.any()) or bool(batch.task_robot_terms.any())


class GnpnPolicy:
    """Greedy allocation first, then up to ``samples`` distinct sampled allocations."""

    def __init__(
        self,
        network: PolicyNetwork,
        card: dict,
        threads: int | None = None,
        name: str = "gnpn",
        arbiter: bool = True,
        arbiter_phases: int = ARBITER_PHASES,
        blind_rival: bool = True,
        fleet_decoding: bool = True,
        fleet_steps: FleetDecoding | None = None,
        large_rounds: int = LARGE_BALANCING_ROUNDS,
    ) -> None:
        if arbiter_phases < 1:
            raise ValueError("arbiter_phases must be at least 1")
        self.network = network.eval()
        self.arbiter = arbiter
        # Phases of the sector cut the arbiter judges (``decoding.arbiter_phases``): fewer
        # cost less of the fast path and choose among fewer cuts.
        self.arbiter_phases = arbiter_phases
        # On a fleet (fleet columns or leg terms not all zero), the greedy allocation of the
        # fleet-blind reading is proposed too (``propose``)
        self.blind_rival = blind_rival
        # On a fleet: service times in the charges, a shared depot's task sets handed to the
        # robots they fit, the arbiter ranking estimated durations (``decoding.decode_greedy``
        # with ``fleets``); the blind reading's rival is decoded as the paper's problem
        self.fleet_decoding = fleet_decoding
        self.fleet_steps = fleet_steps or FleetDecoding()
        if isinstance(large_rounds, bool) or not isinstance(large_rounds, int) or large_rounds < 0:
            raise ValueError("large_rounds must be an integer >= 0")
        # above ARBITER_MAX_TASKS: re-cuts of the phase-0 cut towards equal estimated
        # durations compete with it (``decoding.decode_greedy``)
        self.large_rounds = large_rounds
        self.card = card
        self.name = name
        self.version = str(card.get("version", "unknown"))
        self.sha256 = str(card.get("weights_sha256", ""))
        # What the greedy decoder's arbiter ranks its candidates by: eq. 10 with the paper's
        # weight, the objective the trainer rewards.
        self.objective = Objective()
        if threads is not None:
            # Process-wide in torch; set explicitly so that a server's workers do not each
            # start one thread per core and thrash.
            torch.set_num_threads(threads)

    @property
    def reads_loads(self) -> bool:
        """The network was built with the load and pairing inputs (a checkpoint of format 4
        or later, not migrated from an older one, whose weights on them are zero): the solver
        then gives it shipment and capacity problems as they are, not as unit points."""
        return self.network.config.fleet_inputs and reads_columns(self.network, LOAD_COLUMNS)

    def arbitrates(self, problem: Problem) -> bool:
        """Whether the greedy decoder chooses between the sectors and the rounds' allocation
        (``decoding.arbitrated_allocation``): a sector head, equity rounds, a small instance."""
        config = self.network.config
        return (
            self.arbiter
            and config.sector_head
            and config.rounds > 0
            and problem.num_tasks <= ARBITER_MAX_TASKS
        )

    def without_arbiter(self) -> GnpnPolicy:
        """The same network decoding the sector cut alone (the benchmark's ``gnpn-plain``)."""
        return GnpnPolicy(
            self.network,
            self.card,
            name=f"{self.name}-plain",
            arbiter=False,
            blind_rival=self.blind_rival,
            fleet_decoding=self.fleet_decoding,
            fleet_steps=self.fleet_steps,
            large_rounds=self.large_rounds,
        )

    def served_rounds(self, problem: Problem, batch: GraphBatch) -> int | None:
        """The equity rounds the served forward runs (None: the network's default). The
        arbiter needs the rounds' own allocation, which the network otherwise skips at a single
        depot (the sectors re-cut it whatever it is); one round is enough there."""
        if self.arbitrates(problem) and batch.one_depot_each:
            return ARBITER_ROUNDS
        return None

    def outputs(
        self, problem: Problem, blind: bool = False
    ) -> tuple[NormalizedGraph, PolicyOutputs]:
        """The network's outputs on ``problem``; ``blind``: read as the paper's problem (no
        fleet columns, no leg terms; the skill mask still applies)."""
        graph = normalize(problem)
        return graph, self._forward(problem, self._batch(problem, graph, blind))

    def _batch(self, problem: Problem, graph: NormalizedGraph, blind: bool) -> GraphBatch:
        config = self.network.config
        fleet = config.fleet_inputs and not blind
        return build_batch([graph], config.neighbours, [problem], fleet)

    def _forward(self, problem: Problem, batch: GraphBatch) -> PolicyOutputs:
        with torch.inference_mode():
            return self.network(batch, self.served_rounds(problem, batch))

    def log_probs(self, problem: Problem) -> torch.Tensor:
        return self.outputs(problem)[1].log_probs[:, : problem.num_robots]

    def propose(self, problem: Problem, samples: int, seed: int) -> list[np.ndarray]:
        graph = normalize(problem)
        batch = self._batch(problem, graph, blind=False)
        outputs = self._forward(problem, batch)
        log_probs = outputs.log_probs[:, : problem.num_robots]
        # re-cuts above the arbiter's size on coordinates without windows (the estimates
        # measure the map, not a matrix's costs, and know no waiting); the objective then
        # ranks the cut against them
        measurable = problem.costs is None and not problem.constraints.timed
        large_rounds = self.large_rounds if measurable else 0
        recuts = large_rounds > 0 and problem.num_tasks > ARBITER_MAX_TASKS
        arbiter = self.objective if self.arbitrates(problem) or recuts else None
        allowed = skill_mask(problem) if problem.constraints.has_skills else None
        # one set of estimates for the greedy decoding and the samples (their tours cached)
        fleet = fleet_estimates([problem])[0] if self.fleet_decoding else None
        proposals = decode_greedy(
            log_probs,
            outputs.log_charge,
            [graph],
            arbiter,
            self.arbiter_phases,
            [allowed],
            [fleet],
            self.fleet_steps,
            large_rounds,
        )
        if self.blind_rival and reads_fleet(batch) and not problem.constraints.timed:
            # the fleet-blind reading's greedy allocation competes as the second proposal:
            # what the same network decodes on the paper's tokens alone (for a network whose
            # paper weights never trained on fleets, the checkpoint it started from), so
            # that reading a fleet it has seen little of can add a better plan, never take
            # the blind plan away (docs/training.md); not with windows or shifts, where it
            # served the same plans for the time of one more windowed repair
            blind = self._forward(problem, self._batch(problem, graph, blind=True))
            rival = decode_greedy(
                blind.log_probs[:, : problem.num_robots],
                blind.log_charge,
                [graph],
                arbiter,
                self.arbiter_phases,
                [allowed],
            )[0]
            if rival.tobytes() != proposals[0].tobytes():
                proposals.append(rival)
        if samples > 0 and problem.num_tasks > 0:
            generator = torch.Generator().manual_seed(int(seed))
            drawn = sample(log_probs, samples, generator).numpy()
            if outputs.log_charge is not None:
                # Sampled sectors: the sampled depots of the tasks, cut with noisy charges.
                rng = np.random.default_rng(int(seed))
                noisy = noisy_log_charge(outputs.log_charge.numpy(), samples, rng)
                steps = self.fleet_steps
                drawn = np.stack(
                    [fleet_cut(a, c, graph, fleet, steps) for a, c in zip(drawn, noisy)]
                )
            elif fleet is not None and self.fleet_steps.match_robots:
                drawn = np.stack([fleet.matched(a) for a in drawn])
            drawn = np.stack([compatible(row, allowed, log_probs, graph) for row in drawn])
            # Distinct allocations only: a repeated one would cost routing time for nothing.
            seen = {p.tobytes() for p in proposals}
            for row in drawn:  # keep the draw order (deterministic), drop repeats
                if row.tobytes() not in seen:
                    seen.add(row.tobytes())
                    proposals.append(row)
        if needs_fitting(problem):
            # the capacity mask (``loads``): both nodes of a shipment on one robot, and the
            # load conditions that are cheap to check kept; repeats dropped again
            values = log_probs.numpy()
            fitted, seen = [], set()
            for allocation in proposals:
                row = capacity_fit(problem, allocation, values, graph, allowed).allocation
                if row.tobytes() not in seen:
                    seen.add(row.tobytes())
                    fitted.append(row)
            proposals = fitted
        return proposals
