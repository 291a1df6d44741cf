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
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import torch
from torch import nn

from ..core.errors import ModelError
from .features import GraphBatch


@dataclass(frozen=True)
class PolicyConfig:
    hidden_dim: int = 128
    num_layers: int = 3
    neighbours: int = 10
    logit_clip: float = 10.0
    input_dim: int = 3  # [token, x~, y~] (eq. 19)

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
        return config


#: Bytes of gathered decoder keys (tasks x robots x d float32) built at once.
DECODER_CHUNK_BYTES = 32 * 1024 * 1024
#: Fewest tasks in one decoder chunk.
MIN_CHUNK_ROWS = 16


def chunk_rows(num_robots: int, dim: int, budget_bytes: int) -> int:
    """Tasks per decoder chunk so that one chunk's gathered keys fit ``budget_bytes``."""
    return max(MIN_CHUNK_ROWS, budget_bytes // max(1, num_robots * dim * 4))


def _mlp(inputs: int, hidden: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, outputs))


def _segment_mean(values: torch.Tensor, segment: torch.Tensor, count: int) -> torch.Tensor:
    total = torch.zeros((count, values.shape[1]), dtype=values.dtype).index_add_(0, segment, values)
    size = torch.zeros(count, dtype=values.dtype).index_add_(
        0, segment, torch.ones_like(segment, dtype=values.dtype)
    )
    return total / size.clamp(min=1.0)[:, None]


class SageLayer(nn.Module):
    """Eq. 21-22 with instance context: h <- LN(h + Psi([h; mean_N(h); ctx_T; ctx_R]))."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.psi = _mlp(4 * dim, dim, dim)
        self.norm = nn.LayerNorm(dim)

    def forward(self, h: torch.Tensor, batch: GraphBatch) -> torch.Tensor:
        neighbour_mean = (h[batch.neighbours] * batch.neighbour_weight[..., None]).sum(dim=1)
        graphs = batch.num_graphs
        task_context = _segment_mean(h[batch.is_task], batch.node_graph[batch.is_task], graphs)
        robot_context = _segment_mean(h[~batch.is_task], batch.node_graph[~batch.is_task], graphs)
        message = torch.cat(
            [h, neighbour_mean, task_context[batch.node_graph], robot_context[batch.node_graph]],
            dim=1,
        )
        return self.norm(h + self.psi(message))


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
        self.decoder_chunk_bytes = DECODER_CHUNK_BYTES

    def compatibility(
        self, queries: torch.Tensor, keys: torch.Tensor, task_graph: torch.Tensor
    ) -> torch.Tensor:
        """(T, M) q_i . k_j over the robots of each task's instance (eq. 24).

        The keys gathered per task are a (T, M, d) tensor: 1.2 GiB at 5000 tasks, 500 robots
        and d = 128. It is built ``chunk_rows(M)`` tasks at a time; each task's row is the same
        per-task product whatever the chunk, so the result does not depend on the chunking
        (tested bit for bit)."""
        rows = chunk_rows(keys.shape[1], keys.shape[2], self.decoder_chunk_bytes)
        if queries.shape[0] <= rows:
            return torch.einsum("td,tmd->tm", queries, keys[task_graph])
        # Near-equal chunks of at least MIN_CHUNK_ROWS tasks: a single-row product would go
        # through a different kernel (matrix-vector) and could round differently.
        count = -(-queries.shape[0] // rows)
        chunks = torch.arange(queries.shape[0]).tensor_split(count)
        # One buffer for every chunk's gathered keys: a fresh 32 MiB tensor per chunk left the
        # allocator's heap fragmented (peak RSS 0.7-0.9 GiB above idle at the caps, varying
        # run to run); reused, the peak stays at one chunk. Same values, same kernel.
        buffer = torch.empty((max(len(c) for c in chunks), *keys.shape[1:]), dtype=keys.dtype)
        parts = []
        for index in chunks:
            gathered = buffer[: len(index)]
            torch.index_select(keys, 0, task_graph[index], out=gathered)
            parts.append(torch.einsum("td,tmd->tm", queries[index], gathered))
        return torch.cat(parts)

    def forward(self, batch: GraphBatch) -> torch.Tensor:
        """Log-probabilities (T, M) of each task going to each robot of its instance."""
        h = self.project_norm(self.project(batch.features))
        outputs = []
        for layer in self.layers:
            h = layer(h, batch)
            outputs.append(h)
        h = self.combine(torch.cat(outputs, dim=1))
        queries = self.query(h[batch.task_nodes])  # (T, d)
        keys = self.key(h)[batch.robot_nodes]  # (B, M, d)
        compat = self.compatibility(queries, keys, batch.task_graph)
        compat = compat / math.sqrt(self.config.hidden_dim)
        compat = compat - nn.functional.softplus(self.distance_weight) * batch.task_robot_distance
        clip = self.config.logit_clip
        logits = clip * torch.tanh(compat / clip)
        logits = logits.masked_fill(~batch.robot_mask[batch.task_graph], float("-inf"))
        return torch.log_softmax(logits, dim=1)  # eq. 25
