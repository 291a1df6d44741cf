"""GraphSAGE encoder (paper eq. 20-23) and cross-attention decoder (eq. 24-25).

Choices, and why:
* width 128, 3 SAGE layers (the paper's N = 3-5): the forward pass for n = 1000, m = 10 must
  stay within ~20 ms on one core, and three hops over 10-nearest-neighbour graphs already
  reach ~30 tasks around each node; the per-instance context below carries the rest.
* neighbourhood: each node's k = 10 nearest *tasks* (eq. 21, mean aggregation). Tasks rather
  than all nodes, because robots of a shared depot coincide and would otherwise fill each
  other's neighbourhoods.
* context, beyond the paper: every layer also sees the mean of the instance's task
  embeddings and of its robot embeddings, so a task knows the fleet and a robot knows the
  map (a 'virtual node'; it costs O(N) and makes far-apart nodes talk after one layer).
* each layer is residual with LayerNorm: h <- LN(h + Psi([h; mean_neighbours; ctx_tasks;
  ctx_robots])), which keeps activations on the same scale for n = 10 and n = 5000.
* decoder, eq. 24-25: q_i = W_q h_i (tasks), k_j = W_k h_j (robots),
  logit_ij = q_i . k_j / sqrt(d) - beta * dist(task i, depot j), clipped by C tanh(./C).
  The distance bias (beta >= 0 learned, in canonical units) is our addition: with one depot
  per robot it is a strong prior (go to a near depot); with a shared depot it is the same
  for all robots and has no effect.
* equity rounds, beyond the paper (``rounds`` > 0): the one-shot decoder picks each task's
  robot independently and cannot balance; robots of a shared depot are told apart only by
  their tokens, which stops meaning anything far from the training sizes. Each round re-decodes
  every task knowing the allocation so far: per robot its share of the tasks, its centroid,
  spread and a closed-form tour estimate (2 x depot-to-centroid + 1.786 sigma sqrt(count), the
  Beardwood-Halton-Hammersley constant for a disc), its load against the fleet's mean and max;
  per task and robot the distance to that robot's centroid and whether the task is already
  its. The robot state enters the robot's key and a per-robot bias (the load penalty), the
  distances enter as learned-weight terms, so a round costs O(T x M) and nothing grows as
  T x M x d. A robot's identity then comes from where its tasks are, which does not depend on
  n. The round's weights are shared, so a model can run more rounds than it was trained with.
* sector head, beyond the paper (``sector_head``): robots sharing a depot are best given
  angular sectors (contiguous, no task stranded across the map), but equal-count sectors
  (the sweep) give far sectors tours 15-20 % longer than near ones at n >= 500. The head
  predicts each task's charge (how much of a tour it costs, relative to the instance's mean:
  high far out and where tasks are sparse); the decoder then cuts each shared depot's tasks
  into sectors of equal total charge (``decoding.sector_allocation``). It is trained to
  predict the charges of the balanced sweep (``search.starts.balanced_charges``).
* scores per instance, one matrix product each: (T_b, d) x (d, M_b); no (T, M, d) tensor.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from typing import NamedTuple

import torch
from torch import nn

from ..core.errors import ModelError
from .features import POLAR_FEATURES, GraphBatch
from .fleet import FLEET_COLUMNS, NODE_LAYOUT, TASK_ROBOT_TERMS

#: The paper's node features: [token, x~, y~] (eq. 19).
PAPER_INPUT_DIM = 3
#: With fleet inputs: the paper's three, then the ``fleet.NODE_LAYOUT`` columns.
FLEET_INPUT_DIM = PAPER_INPUT_DIM + FLEET_COLUMNS

START_KINDS = ("decoder", "baseline")


@dataclass(frozen=True)
class PolicyConfig:
    hidden_dim: int = 128
    num_layers: int = 3
    neighbours: int = 10
    logit_clip: float = 10.0
    input_dim: int = FLEET_INPUT_DIM  # [token, x~, y~] (eq. 19), then the fleet columns
    rounds: int = 0  # equity re-decoding rounds after the first allocation (0: the paper's)
    # Where the rounds start: "decoder", the paper's one-shot decoder; "baseline", the
    # sweep / nearest-depot allocation of the canonical instance (the decoder is then unused).
    start: str = "decoder"
    sector_head: bool = False  # predict per-task charges; shared depots get charged sectors
    # Read the fleet (``fleet``): speeds, ends, limits, shifts, service times, windows, skills
    # (as a decoder mask) and matrices; False: coordinates only (input_dim 3).
    fleet_inputs: bool = True

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> PolicyConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ModelError(f"unknown architecture fields {sorted(unknown)}")
        missing = known - set(data)
        if missing:
            raise ModelError(f"architecture is missing fields {sorted(missing)}")
        config = cls(**data)
        if not (1 <= config.num_layers <= 8 and 8 <= config.hidden_dim <= 1024):
            raise ModelError(f"implausible architecture {data}")
        if not (isinstance(config.rounds, int) and 0 <= config.rounds <= 16):
            raise ModelError(f"rounds must be an int in [0, 16], got {config.rounds!r}")
        if config.start not in START_KINDS or (config.start == "baseline" and config.rounds < 1):
            raise ModelError(f"start must be one of {START_KINDS} (baseline needs rounds >= 1)")
        if not isinstance(config.fleet_inputs, bool):
            raise ModelError("fleet_inputs must be true or false")
        expected = FLEET_INPUT_DIM if config.fleet_inputs else PAPER_INPUT_DIM
        if config.input_dim != expected:
            raise ModelError(
                f"input_dim must be {expected} with fleet_inputs = {config.fleet_inputs}, "
                f"got {config.input_dim}"
            )
        return config


def _mlp(inputs: int, hidden: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, outputs))


class SageLayer(nn.Module):
    """Eq. 21-22 with instance context: h <- LN(h + Psi([h; mean_N(h); ctx_T; ctx_R]))."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.psi = _mlp(4 * dim, dim, dim)
        self.norm = nn.LayerNorm(dim)

    def forward(self, h: torch.Tensor, batch: GraphBatch) -> torch.Tensor:
        neighbour_mean = batch.aggregation.matmul(h)
        task_context = batch.task_average.matmul(h)
        robot_context = batch.robot_average.matmul(h)
        # Psi's first layer on [h; mean; ctx_T; ctx_R], split: the context half is the same for
        # every node of an instance, so it is multiplied once per instance, not once per node.
        first, second = self.psi[0], self.psi[2]
        assert isinstance(first, nn.Linear) and isinstance(second, nn.Linear)
        dim = h.shape[1]
        local = torch.cat([h, neighbour_mean], dim=1) @ first.weight[:, : 2 * dim].T
        context = torch.cat([task_context, robot_context], dim=1) @ first.weight[:, 2 * dim :].T
        hidden = torch.relu(local + context[batch.node_graph] + first.bias)
        return self.norm(h + second(hidden))


class PolicyOutputs(NamedTuple):
    """What one forward pass gives: every decoding step's (T, M) log-probabilities and, with
    a sector head, each task's log-charge (T,), centred per instance."""

    rounds: list[torch.Tensor]
    log_charge: torch.Tensor | None

    @property
    def log_probs(self) -> torch.Tensor:
        return self.rounds[-1]


class PolicyNetwork(nn.Module):
    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        self.config = config
        d = config.hidden_dim
        self.project = _mlp(config.input_dim, d, d)  # eq. 20
        self.project_norm = nn.LayerNorm(d)
        self.layers = nn.ModuleList(SageLayer(d) for _ in range(config.num_layers))
        self.combine = _mlp(config.num_layers * d, d, d)  # eq. 23 (Xi)
        self.query = nn.Linear(d, d, bias=False)  # eq. 24, W^q
        self.key = nn.Linear(d, d, bias=False)  # eq. 24, W^r
        # softplus(-1) ~ 0.31: a mild pull towards near depots at initialization.
        self.distance_weight = nn.Parameter(torch.tensor(-1.0))
        self.equity = EquityRound(d) if config.rounds > 0 else None
        # input: the task's embedding and the coarse polar level around its depot
        self.charge = _mlp(d + POLAR_FEATURES, d, 1) if config.sector_head else None
        # Weights of the start- and end-leg terms (``fleet.task_robot_terms``) in every
        # decoding step's logits; zero at initialization, so a network migrated from one
        # without fleet inputs decodes as it did.
        self.leg_weight = (
            nn.Parameter(torch.zeros(TASK_ROBOT_TERMS)) if config.fleet_inputs else None
        )

    def encode(self, batch: GraphBatch) -> torch.Tensor:
        """Node embeddings (N, d), eq. 20-23."""
        features = batch.features
        if features.shape[1] == PAPER_INPUT_DIM < self.config.input_dim:
            # a batch built without fleet columns is the paper's problem, whose columns are 0
            padding = torch.zeros((features.shape[0], FLEET_COLUMNS), dtype=features.dtype)
            features = torch.cat([features, padding], dim=1)
        h = self.project_norm(self.project(features))
        outputs = []
        for layer in self.layers:
            h = layer(h, batch)
            outputs.append(h)
        return self.combine(torch.cat(outputs, dim=1))

    def _finish(self, compat: torch.Tensor, batch: GraphBatch) -> torch.Tensor:
        clip = self.config.logit_clip
        logits = clip * torch.tanh(compat / clip)
        # padding robots, and robots that lack a skill the task needs, are never chosen
        allowed = batch.robot_mask[batch.task_graph] & batch.task_allowed
        logits = logits.masked_fill(~allowed, float("-inf"))
        return torch.log_softmax(logits, dim=1)  # eq. 25

    def forward_rounds(self, batch: GraphBatch, rounds: int | None = None) -> list[torch.Tensor]:
        """Log-probabilities (T, M) of every decoding step (see ``decode_rounds``)."""
        return self.decode_rounds(self.encode(batch), batch, rounds)

    def decode_rounds(
        self, h: torch.Tensor, batch: GraphBatch, rounds: int | None = None
    ) -> list[torch.Tensor]:
        """The paper's decoder (start "decoder"), then each equity round, which starts from
        the previous step's greedy allocation (or, first, the baseline allocation with start
        "baseline"); no gradient flows through an allocation."""
        distance_bias = nn.functional.softplus(self.distance_weight) * batch.task_robot_distance
        if self.leg_weight is not None:
            distance_bias = distance_bias + batch.task_robot_terms @ self.leg_weight
        results: list[torch.Tensor] = []
        if self.config.start == "decoder":
            queries = self.query(h[batch.task_nodes])  # (T, d), eq. 24
            keys = self.key(h)[batch.robot_nodes]  # (B, M, d)
            compat = instance_scores(queries, keys, batch) / math.sqrt(self.config.hidden_dim)
            results.append(self._finish(compat - distance_bias, batch))
        total = self.config.rounds if rounds is None else rounds
        if total > 0 and self.equity is None:
            raise ValueError("this network has no equity rounds")
        if total == 0 and not results:
            # no round from a baseline start: the start allocation itself, with certainty
            chosen = nn.functional.one_hot(batch.start_allocation(), batch.robot_mask.shape[1])
            certain = torch.zeros(chosen.shape).masked_fill(chosen == 0, float("-inf"))
            return [certain]
        if total > 0:
            assert self.equity is not None
            prepared = self.equity.prepare(h, batch)
            for _ in range(total):
                allocation = (
                    results[-1].detach().argmax(dim=1) if results else batch.start_allocation()
                )
                state = RobotState.of(allocation, batch)
                scores = self.equity(prepared, batch, state) - distance_bias
                results.append(self._finish(scores, batch))
        return results

    def log_charge(self, h: torch.Tensor, batch: GraphBatch) -> torch.Tensor:
        """(T,) predicted log-charge of every task, minus its instance's mean (only ratios of
        charges matter to the sectors)."""
        assert self.charge is not None
        raw = self.charge(torch.cat([h[batch.task_nodes], batch.task_polar], dim=1)).squeeze(1)
        graphs = batch.num_graphs
        total = torch.zeros(graphs, dtype=raw.dtype).index_add(0, batch.task_graph, raw)
        count = torch.tensor(batch.num_tasks, dtype=raw.dtype).clamp(min=1.0)
        return raw - (total / count)[batch.task_graph]

    def forward(self, batch: GraphBatch, rounds: int | None = None) -> PolicyOutputs:
        """Every decoding step's log-probabilities (T, M) of each task going to each robot of
        its instance, and the sector head's log-charges where the network has one.

        With a sector head, a start from the baseline and one depot per instance, the rounds
        are skipped when ``rounds`` is not given outside training: the sectors re-cut all of a
        depot's tasks whatever robot the rounds chose, so the sector cut is the same (1-2 ms
        less at n = 50). Serving passes ``rounds`` where its arbiter compares the sectors with
        the rounds' own allocation (``policy.GnpnPolicy.arbitrates``)."""
        h = self.encode(batch)
        if (
            rounds is None
            and not torch.is_grad_enabled()
            and self.charge is not None
            and self.config.start == "baseline"
            and batch.one_depot_each
        ):
            rounds = 0
        steps = self.decode_rounds(h, batch, rounds)
        return PolicyOutputs(steps, self.log_charge(h, batch) if self.charge is not None else None)


def instance_scores(queries: torch.Tensor, keys: torch.Tensor, batch: GraphBatch) -> torch.Tensor:
    """(T, M) q_i . k_j over the robots of each task's instance: one (T_b, d) x (d, M) product
    per instance, so memory stays O(T x M) at the caps (5000 tasks, 500 robots)."""
    if batch.num_graphs == 1:
        return queries @ keys[0].T
    parts = []
    start = 0
    for b, count in enumerate(batch.num_tasks):
        parts.append(queries[start : start + count] @ keys[b].T)
        start += count
    return torch.cat(parts)


#: Beardwood-Halton-Hammersley: a TSP through N uniform points of area A is ~0.7124 sqrt(N A);
#: for a disc whose points have spread sigma (A = 2 pi sigma^2) that is ~1.786 sigma sqrt(N).
TOUR_PER_SPREAD = 1.786
#: Scale of the equity round's geometric weights (see EquityRound).
GEOMETRY_GAIN = 5.0


def _inverse_softplus(value: float) -> float:
    return math.log(math.expm1(value))


#: Robot state features (RobotState.features).
STATE_FEATURES = 8


class RobotState:
    """What each robot holds under an allocation, in the canonical frame (all (B, M, .))."""

    def __init__(
        self,
        allocation: torch.Tensor,
        centroid: torch.Tensor,
        spread: torch.Tensor,
        features: torch.Tensor,
    ) -> None:
        self.allocation = allocation  # (T,)
        self.centroid = centroid  # (B, M, 2); the depot where a robot has no task
        self.spread = spread  # (B, M) RMS distance of its tasks to the centroid
        self.features = features  # (B, M, STATE_FEATURES)

    @classmethod
    def of(cls, allocation: torch.Tensor, batch: GraphBatch) -> RobotState:
        graphs, slots = batch.robot_mask.shape
        points = batch.features[batch.task_nodes, 1:3]  # (T, 2)
        depots = batch.features[batch.robot_nodes, 1:3]  # (B, M, 2)
        slot = batch.task_graph * slots + allocation
        flat = graphs * slots
        dtype = points.dtype
        count = torch.zeros(flat, dtype=dtype).index_add_(
            0, slot, torch.ones_like(slot, dtype=dtype)
        )
        total = torch.zeros((flat, 2), dtype=dtype).index_add_(0, slot, points)
        square = torch.zeros(flat, dtype=dtype).index_add_(0, slot, (points**2).sum(dim=1))
        count = count.view(graphs, slots)
        occupied = count > 0
        safe = count.clamp(min=1.0)
        mean = total.view(graphs, slots, 2) / safe[..., None]
        centroid = torch.where(occupied[..., None], mean, depots)
        variance = square.view(graphs, slots) / safe - (mean**2).sum(dim=-1)
        spread = torch.where(occupied, variance.clamp(min=0.0).sqrt(), torch.zeros_like(count))
        offset = centroid - depots
        tour = 2.0 * offset.norm(dim=-1) + TOUR_PER_SPREAD * spread * count.sqrt()
        mask = batch.robot_mask.to(dtype)
        robots = mask.sum(dim=1, keepdim=True)
        tasks = torch.tensor(batch.num_tasks, dtype=dtype)[:, None].clamp(min=1.0)
        mean_tour = (tour * mask).sum(dim=1, keepdim=True) / robots
        max_tour = (tour * mask).amax(dim=1, keepdim=True)
        features = torch.stack(
            [
                count * robots / tasks,  # 1 = a fair share of the tasks
                tour / mean_tour.clamp(min=1e-6),
                tour / max_tour.clamp(min=1e-6),
                tour,
                offset[..., 0],
                offset[..., 1],
                spread,
                (~occupied).to(dtype),
            ],
            dim=-1,
        )
        return cls(allocation, centroid, spread * mask, features * mask[..., None])


class EquityRound(nn.Module):
    """One re-decoding round: logit_ij = q_i . (k_j + S(state_j)) / sqrt(d) + b(state_j)
    - w_c dist(i, centroid_j) - w_s dist^2 / (2 spread_j^2 + eps) + w_m [task i is j's]."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.query = nn.Linear(dim, dim, bias=False)
        self.key = nn.Linear(dim, dim, bias=False)
        self.state = _mlp(STATE_FEATURES, dim, dim)
        self.bias = _mlp(STATE_FEATURES, 32, 1)
        # The geometric weights are GEOMETRY_GAIN x softplus(p): the gain lets them grow to the
        # tens a sharp, contiguous partition needs at the learning rate of the other weights.
        # At initialization the round is a soft k-means step (Gaussian in the distance to each
        # robot's centroid over its spread, a pull towards the centroid, a bonus for staying):
        # a spatially coherent start that the learned terms bend towards balance.
        self.centroid_weight = nn.Parameter(torch.tensor(_inverse_softplus(2.0 / GEOMETRY_GAIN)))
        self.spread_weight = nn.Parameter(torch.tensor(_inverse_softplus(1.0 / GEOMETRY_GAIN)))
        self.member_weight = nn.Parameter(torch.tensor(1.0 / GEOMETRY_GAIN))
        self.scale = math.sqrt(dim)

    def prepare(self, h: torch.Tensor, batch: GraphBatch) -> tuple[torch.Tensor, torch.Tensor]:
        """The rounds' queries (T, d) and state-free keys (B, M, d): the same every round."""
        return self.query(h[batch.task_nodes]), self.key(h)[batch.robot_nodes]

    def forward(
        self,
        prepared: tuple[torch.Tensor, torch.Tensor],
        batch: GraphBatch,
        state: RobotState,
    ) -> torch.Tensor:
        queries, keys = prepared
        keys = keys + self.state(state.features)
        compat = instance_scores(queries, keys, batch) / self.scale
        compat = compat + self.bias(state.features).squeeze(-1)[batch.task_graph]
        points = batch.features[batch.task_nodes, 1:3]
        to_centroid = (state.centroid[batch.task_graph] - points[:, None, :]).norm(dim=-1)
        spread = state.spread[batch.task_graph]
        member = nn.functional.one_hot(state.allocation, batch.robot_mask.shape[1])
        gain = GEOMETRY_GAIN
        return (
            compat
            - gain * nn.functional.softplus(self.centroid_weight) * to_centroid
            - gain
            * nn.functional.softplus(self.spread_weight)
            * to_centroid**2
            / (2 * spread**2 + 1e-3)
            + gain * self.member_weight * member.to(compat.dtype)
        )


def reads_columns(network: PolicyNetwork, columns: Sequence[str]) -> bool:
    """Some weight of the input projection on one of the fleet ``columns``
    (``fleet.NODE_LAYOUT`` names) is not zero: the network can tell them apart from the
    paper's zeros. False for a network without fleet inputs."""
    if not network.config.fleet_inputs:
        return False
    index = [PAPER_INPUT_DIM + NODE_LAYOUT.index(name) for name in columns]
    first = network.project[0]
    assert isinstance(first, nn.Linear)
    return bool(first.weight[:, index].detach().any())
