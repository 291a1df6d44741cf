"""Training the gnPN policy: imitation warm start, then the paper's bootstrapped REINFORCE.

Algorithm 1 of the paper, step by step (line numbers of the paper in brackets):
  [1]   baseline model <- copy of the current model
  [2]   a fixed evaluation set (seeded, disjoint from the benchmark's seeds)
  [4]   each step draws B instances mixing single-depot, multi-depot and mixed fleets with
        n ~ U[n_min, n_max], m ~ U[m_min, m_max]
  [5-7] one forward pass for the whole batch; K allocations sampled per instance; rewards
        R = -objective (eq. 10) with the serving LKH routing
  [8-10] the baseline model's greedy allocation of the same instance gives b
  [11-12] REINFORCE with the relative advantage of eq. 28: (b_cost - cost) / b_cost
  [13-15] every T steps the current model replaces the baseline model if it is better on the
        evaluation set by a one-sided paired t-test (as in Kool et al.).
Before that, ``imitation_steps`` of cross-entropy on the sweep / nearest-depot allocation in
the canonical frame move the greedy policy off the collapse it starts in (TRAINING-NOTES).

Scale-out: under ``torchrun`` every process trains on its own instances and DDP (gloo on the
CPU) averages the gradients, so all processes hold identical weights.
"""

from __future__ import annotations

import copy
import json
import math
import os
import platform
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import safetensors.torch
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel

from ..core.generators import Fleet, random_problem
from ..core.normalize import NormalizedGraph, normalize
from ..core.objective import Objective
from ..core.problem import Problem
from ..hardware import cpu_model
from ..policy.checkpoint import save_checkpoint
from ..policy.decoding import greedy, sample
from ..policy.features import GraphBatch, build_batch
from ..policy.network import PolicyConfig, PolicyNetwork
from .rewards import RewardComputer
from .teacher import load_refined_dataset, teacher_labels

FLEETS = (Fleet.SINGLE, Fleet.MULTI, Fleet.MIXED)


@dataclass(frozen=True)
class TrainConfig:
    seed: int = 1
    n_min: int = 20
    n_max: int = 120
    m_min: int = 2
    m_max: int = 10
    fleet_weights: tuple[float, float, float] = (0.5, 0.25, 0.25)  # single, multi, mixed
    batch_size: int = 16  # instances per step (per process under torchrun)
    samples: int = 8  # K sampled allocations per instance
    imitation_steps: int = 1000
    imitation_batch_size: int = 32
    imitation_lr: float = 1e-3
    rl_steps: int = 4000
    learning_rate: float = 1e-4
    grad_clip: float = 1.0
    makespan_weight: float = 0.9
    eval_every: int = 100  # T of Algorithm 1
    eval_instances: int = 64
    eval_seed: int = 20_261_213  # never used by the benchmark sets (seeds 0-2)
    significance: float = 0.05
    save_every: int = 100
    reward_workers: int = 2
    lkh_max_trials: int | None = None  # None: the serving LKH settings
    # Imitation teacher: "" = the sweep / nearest-depot allocator on freshly drawn instances;
    # otherwise an .npz of search-refined allocations (service.training.teacher).
    teacher_dataset: str = ""
    architecture: PolicyConfig = field(default_factory=PolicyConfig)

    def to_dict(self) -> dict:
        data = asdict(self)
        data["architecture"] = self.architecture.to_dict()
        return data

    @classmethod
    def from_dict(cls, data: dict) -> TrainConfig:
        data = dict(data)
        data["architecture"] = PolicyConfig.from_dict(data["architecture"])
        data["fleet_weights"] = tuple(data["fleet_weights"])
        return cls(**data)


def draw_instances(rng: np.random.Generator, config: TrainConfig, count: int) -> list[Problem]:
    """Algorithm 1 line 4: mixed fleets, random sizes."""
    problems = []
    for _ in range(count):
        fleet = FLEETS[int(rng.choice(3, p=np.asarray(config.fleet_weights)))]
        n = int(rng.integers(config.n_min, config.n_max + 1))
        m = int(rng.integers(config.m_min, config.m_max + 1))
        problems.append(random_problem(rng, n, m, fleet))
    return problems


def evaluation_set(config: TrainConfig) -> list[Problem]:
    return draw_instances(np.random.default_rng(config.eval_seed), config, config.eval_instances)


def split_by_instance(values: torch.Tensor, graphs: list[NormalizedGraph]) -> list[torch.Tensor]:
    """Cut a (..., T) tensor of per-task values into one block per instance."""
    sizes = [g.num_tasks for g in graphs]
    return list(torch.split(values, sizes, dim=-1))


def greedy_allocations(
    network: PolicyNetwork, graphs: list[NormalizedGraph], batch: GraphBatch | None = None
) -> list[np.ndarray]:
    """Greedy allocation of every instance; pass ``batch`` when it is already built."""
    batch = batch if batch is not None else build_batch(graphs, network.config.neighbours)
    with torch.inference_mode():
        log_probs = network(batch)
    return [block.numpy() for block in split_by_instance(greedy(log_probs), graphs)]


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


def _distributed() -> tuple[int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("gloo")
    return (dist.get_rank(), world) if world > 1 else (0, 1)


class Trainer:
    def __init__(
        self, config: TrainConfig, run_dir: str | Path, quiet: bool = False, threads: int = 1
    ):
        # One torch thread: routing runs in worker processes on the other cores, and a second
        # torch thread competing with them costs more in spin-waits than it gains.
        torch.set_num_threads(threads)
        self.config = config
        self.run_dir = Path(run_dir)
        self.rank, self.world = _distributed()
        self.quiet = quiet or self.rank != 0
        torch.manual_seed(config.seed)  # identical initial weights in every process
        self.network = PolicyNetwork(config.architecture)
        self.model = DistributedDataParallel(self.network) if self.world > 1 else self.network
        self.baseline = copy.deepcopy(self.network).eval()
        self.optimizer = torch.optim.Adam(self.network.parameters(), lr=config.imitation_lr)
        self.rng = np.random.default_rng([config.seed, self.rank])
        self.sampler = torch.Generator().manual_seed(config.seed * 1000 + self.rank)
        self.objective = Objective(config.makespan_weight)
        workers = config.reward_workers if self.world == 1 else 0
        self.rewards = RewardComputer(self.objective, workers, config.lkh_max_trials)
        self.step = 0
        self.wall_time = 0.0
        self.baseline_replacements = 0
        self.eval_problems = evaluation_set(config)
        self.eval_graphs = [normalize(p) for p in self.eval_problems]
        # The evaluation set is fixed, so its graph batch is built once for every evaluation.
        self.eval_batch = build_batch(self.eval_graphs, config.architecture.neighbours)
        self._baseline_eval: np.ndarray | None = None
        self.teacher_items = (
            load_refined_dataset(config.teacher_dataset) if config.teacher_dataset else None
        )

    # ---------------------------------------------------------------- evaluation
    def evaluate(self, network: PolicyNetwork) -> np.ndarray:
        allocations = greedy_allocations(network, self.eval_graphs, self.eval_batch)
        costs = self.rewards.costs(self.eval_problems, allocations)
        return np.array([c[0] for c in costs])

    def maybe_replace_baseline(self) -> dict:
        """Algorithm 1 lines 13-15, with a significance test."""
        current = self.evaluate(self.network)
        if self._baseline_eval is None:
            self._baseline_eval = self.evaluate(self.baseline)
        p = paired_one_sided_p(current, self._baseline_eval)
        better = current.mean() < self._baseline_eval.mean()
        replaced = bool(better and p < self.config.significance)
        if replaced:
            self.baseline.load_state_dict(self.network.state_dict())
            self._baseline_eval = current
            self.baseline_replacements += 1
        return {
            "eval_cost": float(current.mean()),
            "eval_baseline_cost": float(self._baseline_eval.mean()),
            "p_value": p,
            "baseline_replaced": replaced,
        }

    # ---------------------------------------------------------------- steps
    def imitation_step(self) -> dict:
        size = self.config.imitation_batch_size
        if self.teacher_items is not None:
            picked = self.rng.choice(len(self.teacher_items), size=size, replace=False)
            graphs = [normalize(self.teacher_items[i][0]) for i in picked]
            labels = torch.from_numpy(np.concatenate([self.teacher_items[i][1] for i in picked]))
        else:
            graphs = [normalize(p) for p in draw_instances(self.rng, self.config, size)]
            labels = torch.from_numpy(np.concatenate([teacher_labels(g) for g in graphs]))
        log_probs = self.model(build_batch(graphs, self.network.config.neighbours))
        loss = torch.nn.functional.nll_loss(log_probs, labels)
        self._apply(loss)
        accuracy = float((log_probs.argmax(1) == labels).float().mean())
        return {"phase": "imitation", "loss": float(loss.detach()), "accuracy": accuracy}

    def reinforce_step(self) -> dict:
        config = self.config
        problems = draw_instances(self.rng, config, config.batch_size)
        graphs = [normalize(p) for p in problems]
        batch = build_batch(graphs, self.network.config.neighbours)
        log_probs = self.model(batch)
        choices = sample(log_probs.detach(), config.samples, self.sampler)  # (K, T)
        per_task = log_probs.gather(1, choices.T)  # (T, K)
        sample_blocks = split_by_instance(choices, graphs)
        baseline_blocks = greedy_allocations(self.baseline, graphs, batch)  # same batch
        costs = self.rewards.costs(problems, [b.numpy() for b in sample_blocks])
        baseline_costs = self.rewards.costs(problems, baseline_blocks)
        advantages = []
        for cost, base in zip(costs, baseline_costs):
            b = max(float(base[0]), 1e-9)
            advantages.append((b - cost) / b)  # eq. 28: relative advantage, positive = better
        advantage = torch.from_numpy(np.stack(advantages)).float()  # (B, K)
        log_likelihood = torch.stack(
            [block.sum(dim=-1) for block in split_by_instance(per_task.T, graphs)]
        )  # (B, K): sum over the instance's tasks of log p(a_t)
        loss = -(advantage * log_likelihood).mean()
        self._apply(loss)
        return {
            "phase": "reinforce",
            "loss": float(loss.detach()),
            "cost": float(np.mean([c.mean() for c in costs])),
            "baseline_cost": float(np.mean([b[0] for b in baseline_costs])),
            "advantage": float(advantage.mean()),
        }

    def _apply(self, loss: torch.Tensor) -> None:
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.network.parameters(), self.config.grad_clip)
        self.optimizer.step()

    # ---------------------------------------------------------------- loop
    def run(self, until_step: int | None = None) -> None:
        from tqdm import tqdm

        config = self.config
        total = config.imitation_steps + config.rl_steps
        end = min(total, until_step) if until_step is not None else total
        log_path = self.run_dir / "log.jsonl"
        self.run_dir.mkdir(parents=True, exist_ok=True)
        bar = tqdm(total=end, initial=self.step, disable=self.quiet, desc="train", unit="step")
        with open(log_path, "a") as log:
            while self.step < end:
                started = time.perf_counter()
                if self.step == config.imitation_steps:
                    for group in self.optimizer.param_groups:
                        group["lr"] = config.learning_rate
                    # The imitation model is where the bootstrapped baseline starts (line 1).
                    self.baseline.load_state_dict(self.network.state_dict())
                    self._baseline_eval = None
                if self.step < config.imitation_steps:
                    record = self.imitation_step()
                else:
                    record = self.reinforce_step()
                self.step += 1
                self.wall_time += time.perf_counter() - started
                if self.step > config.imitation_steps and self.step % config.eval_every == 0:
                    record.update(self.maybe_replace_baseline())
                elif self.step == config.imitation_steps:
                    record.update({"eval_cost": float(self.evaluate(self.network).mean())})
                record.update({"step": self.step, "wall_time_s": round(self.wall_time, 2)})
                if self.rank == 0:
                    log.write(json.dumps(record) + "\n")
                    log.flush()
                bar.update(1)
                shown = {k: round(v, 4) for k, v in record.items() if isinstance(v, float)}
                bar.set_postfix(shown, refresh=False)
                if self.rank == 0 and (self.step % config.save_every == 0 or self.step == end):
                    self.save_state()
        bar.close()

    def initialize_from(self, directory: str | Path) -> None:
        """Start from a served checkpoint's weights (e.g. to fine-tune it further)."""
        from ..policy.checkpoint import load_network

        network, _ = load_network(directory)
        if network.config != self.network.config:
            raise ValueError("the checkpoint's architecture differs from the run's")
        self.network.load_state_dict(network.state_dict())
        self.baseline.load_state_dict(network.state_dict())

    # ---------------------------------------------------------------- persistence
    def save_state(self) -> None:
        """Resumable state: weights, baseline, optimizer and RNGs (safetensors + JSON)."""
        tensors = {f"model.{k}": v for k, v in self.network.state_dict().items()}
        tensors.update({f"baseline.{k}": v for k, v in self.baseline.state_dict().items()})
        optimizer_state = self.optimizer.state_dict()
        for index, slots in optimizer_state["state"].items():
            for key, value in slots.items():
                tensors[f"optimizer.{index}.{key}"] = value
        tensors["rng.torch_sampler"] = self.sampler.get_state()
        tensors = {k: v.detach().contiguous().clone() for k, v in tensors.items()}
        meta = {
            "config": self.config.to_dict(),
            "step": self.step,
            "wall_time_s": self.wall_time,
            "baseline_replacements": self.baseline_replacements,
            "optimizer_param_groups": optimizer_state["param_groups"],
            "numpy_rng": self.rng.bit_generator.state,
            "baseline_eval": None if self._baseline_eval is None else self._baseline_eval.tolist(),
        }
        state_path = self.run_dir / "state.safetensors"
        safetensors.torch.save_file(tensors, str(state_path) + ".tmp")
        os.replace(str(state_path) + ".tmp", state_path)
        (self.run_dir / "state.json.tmp").write_text(json.dumps(meta, indent=1))
        os.replace(self.run_dir / "state.json.tmp", self.run_dir / "state.json")

    @classmethod
    def resume(cls, run_dir: str | Path, quiet: bool = False, **overrides) -> Trainer:
        run_dir = Path(run_dir)
        meta = json.loads((run_dir / "state.json").read_text())
        config_data = {**meta["config"], **overrides}
        trainer = cls(TrainConfig.from_dict(config_data), run_dir, quiet=quiet)
        tensors = safetensors.torch.load_file(str(run_dir / "state.safetensors"))
        trainer.network.load_state_dict(
            {k[6:]: v for k, v in tensors.items() if k.startswith("model.")}, strict=True
        )
        trainer.baseline.load_state_dict(
            {k[9:]: v for k, v in tensors.items() if k.startswith("baseline.")}, strict=True
        )
        slots: dict[int, dict] = {}
        for key, value in tensors.items():
            if key.startswith("optimizer."):
                _, index, name = key.split(".", 2)
                slots.setdefault(int(index), {})[name] = value
        trainer.optimizer.load_state_dict(
            {"state": slots, "param_groups": meta["optimizer_param_groups"]}
        )
        trainer.sampler.set_state(tensors["rng.torch_sampler"])
        trainer.rng.bit_generator.state = meta["numpy_rng"]
        trainer.step = meta["step"]
        trainer.wall_time = meta["wall_time_s"]
        trainer.baseline_replacements = meta["baseline_replacements"]
        if meta["baseline_eval"] is not None:
            trainer._baseline_eval = np.array(meta["baseline_eval"])
        return trainer

    def best_network(self) -> PolicyNetwork:
        """The current model or the bootstrapped baseline, whichever is better on the eval set.

        The baseline is only replaced on a significant win, so a current model that is better
        but not yet significantly so would otherwise be thrown away at the end of a run.
        """
        if self.step <= self.config.imitation_steps:
            return self.network
        if self._baseline_eval is None:
            self._baseline_eval = self.evaluate(self.baseline)
        current = self.evaluate(self.network)
        return self.network if current.mean() < self._baseline_eval.mean() else self.baseline

    def export(self, directory: str | Path, evaluation: dict | None = None, network=None) -> dict:
        """The served checkpoint (by default the better of current and baseline model)."""
        network = network if network is not None else self.best_network()
        card = {
            "version": f"{time.strftime('%Y%m%d')}-s{self.config.seed}-step{self.step}",
            "training": {
                "config": self.config.to_dict(),
                "seed": self.config.seed,
                "steps": self.step,
                "imitation_steps": min(self.step, self.config.imitation_steps),
                "reinforce_steps": max(0, self.step - self.config.imitation_steps),
                "baseline_replacements": self.baseline_replacements,
                "wall_time_s": round(self.wall_time, 1),
                "processes": self.world,
                "hardware": {
                    "machine": platform.machine(),
                    "processor": cpu_model(),
                    "cpu_count": os.cpu_count(),
                    "torch": torch.__version__,
                    "torch_threads": torch.get_num_threads(),
                },
            },
            "evaluation": evaluation or {},
        }
        return save_checkpoint(directory, network, card)

    def close(self) -> None:
        self.rewards.close()
