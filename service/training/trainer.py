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
the canonical frame move the greedy policy off the collapse it starts in (docs/training-notes.md).

The pieces live beside this loop: ``config`` (TrainConfig), ``baseline`` (the bootstrapped
REINFORCE baseline and its t-test), ``run_state`` (save / resume / export), ``rewards`` (LKH
costs in worker processes), ``teacher`` (imitation labels).

Scale-out: under ``torchrun`` every process trains on its own instances and DDP (gloo on the
CPU) averages the gradients, so all processes hold identical weights.
"""

from __future__ import annotations

import json
import os
import time
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel

from ..core.generators import Fleet, TaskLayout, random_problem
from ..core.normalize import normalize
from ..core.objective import Objective
from ..core.problem import Problem
from ..policy.decoding import compatible, fleet_cut, fleet_estimates, sample, sweep_order
from ..policy.features import build_batch
from ..policy.network import PAPER_INPUT_DIM, PolicyNetwork
from .baseline import (
    BootstrappedBaseline,
    greedy_allocations,
    paired_one_sided_p,
    split_by_instance,
)
from .config import TrainConfig
from .exploration import angular_noise, per_task_noise
from .families import family_problem
from .imitation import centred_log, charge_loss, depot_log_probs, matched_loss
from .rewards import RewardComputer
from .run_state import (
    export_checkpoint,
    lineage,
    load_run_state,
    read_run_config,
    save_run_state,
)
from .teacher import load_charge_dataset, load_refined_dataset, teacher_labels

__all__ = ["Trainer", "TrainConfig", "draw_instances", "evaluation_set", "paired_one_sided_p"]

FLEETS = (Fleet.SINGLE, Fleet.MULTI, Fleet.MIXED)


def draw_instances(
    rng: np.random.Generator, config: TrainConfig, count: int, largest_n: int | None = None
) -> list[Problem]:
    """Algorithm 1 line 4: mixed fleets, random sizes (or the config's ``sizes``, those up to
    ``largest_n`` where a curriculum stage caps them), a ``clustered_fraction`` of them
    clustered; with ``families``, each instance of a family drawn by weight."""
    problems = []
    sizes = config.sizes
    if largest_n is not None and sizes:
        capped = tuple(pair for pair in sizes if pair[0] <= largest_n)
        sizes = capped or (min(sizes),)
    weights = np.array([w for _, w in config.families], dtype=np.float64)
    for _ in range(count):
        if config.families:
            family = config.families[int(rng.choice(len(weights), p=weights / weights.sum()))][0]
            n, m = sizes[int(rng.integers(len(sizes)))] if sizes else _uniform_size(rng, config)
            problems.append(family_problem(rng, family, n, m))
            continue
        fleet = FLEETS[int(rng.choice(3, p=np.asarray(config.fleet_weights)))]
        if sizes:
            n, m = sizes[int(rng.integers(len(sizes)))]
        else:
            n, m = _uniform_size(rng, config)
        # No draw when the share is 0, so runs from before the field see the same instances.
        clustered = config.clustered_fraction > 0 and rng.random() < config.clustered_fraction
        layout = TaskLayout.CLUSTERED if clustered else TaskLayout.UNIFORM
        problems.append(random_problem(rng, n, m, fleet, layout))
    return problems


def freeze_paper_weights(network: PolicyNetwork) -> None:
    """Drop every gradient but the fleet inputs' (``TrainConfig.fleet_weights_only``): Adam
    skips a parameter without a gradient, and the projection's paper columns get a zero one
    (their Adam moments stay zero, so they do not move)."""
    for name, parameter in network.named_parameters():
        if name == "leg_weight":
            continue
        if name == "project.0.weight" and parameter.grad is not None:
            parameter.grad[:, :PAPER_INPUT_DIM] = 0.0
            continue
        parameter.grad = None


def _uniform_size(rng: np.random.Generator, config: TrainConfig) -> tuple[int, int]:
    n = int(rng.integers(config.n_min, config.n_max + 1))
    m = int(rng.integers(config.m_min, config.m_max + 1))
    return n, m


def evaluation_set(config: TrainConfig) -> list[Problem]:
    return draw_instances(np.random.default_rng(config.eval_seed), config, config.eval_instances)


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
        self.optimizer = torch.optim.Adam(self.network.parameters(), lr=config.imitation_lr)
        self.rng = np.random.default_rng([config.seed, self.rank])
        self.sampler = torch.Generator().manual_seed(config.seed * 1000 + self.rank)
        self.objective = Objective(config.makespan_weight)
        workers = config.reward_workers if self.world == 1 else 0
        self.rewards = RewardComputer(self.objective, workers, config.lkh_max_trials)
        self.step = 0
        self.wall_time = 0.0
        # The machine the loaded state's steps ran on (``run_state``); None for a new run or
        # an old state, and reset once this process trains (its steps run here).
        self.training_hardware: dict[str, Any] | None = None
        #: the served checkpoint the weights started from (``initialize_from``), as its card
        #: says (``run_state.lineage``); None from scratch
        self.started_from: dict[str, Any] | None = None
        self.eval_problems = evaluation_set(config)
        self.eval_graphs = [normalize(p) for p in self.eval_problems]
        # The evaluation set is fixed, so its graph batch is built once for every evaluation.
        self.eval_batch = self._batch(self.eval_graphs, self.eval_problems)
        self.baseline = BootstrappedBaseline(self.network, self.evaluate, config.significance)
        if config.charge_dataset and not config.architecture.sector_head:
            raise ValueError("a charge dataset needs an architecture with sector_head = true")
        self.curriculum = config.make_curriculum()

    def _batch(self, graphs: list, problems: list[Problem] | None) -> Any:
        """The network's batch of ``graphs`` (normalized ``problems``: the fleet columns)."""
        architecture = self.config.architecture
        return build_batch(graphs, architecture.neighbours, problems, architecture.fleet_inputs)

    # ---------------------------------------------------------------- evaluation

    # The datasets load at the first imitation step that needs them: a run resumed only to
    # export or evaluate its model needs neither (nor the disk they live on).
    @cached_property
    def teacher_items(self) -> list[tuple[Problem, np.ndarray]] | None:
        """The teacher's (problem, search-refined allocation) pairs, or None without one."""
        path = self.config.teacher_dataset
        return load_refined_dataset(path) if path else None

    @cached_property
    def teacher_sizes(self) -> np.ndarray:
        return np.array([p.num_tasks for p, _ in self.teacher_items or []])

    @cached_property
    def charge_items(self) -> list[tuple[Problem, np.ndarray]] | None:
        """The (problem, balanced-sweep charges) pairs, or None without a charge dataset."""
        path = self.config.charge_dataset
        return load_charge_dataset(path) if path else None

    @cached_property
    def charge_sizes(self) -> np.ndarray:
        return np.array([p.num_tasks for p, _ in self.charge_items or []])

    def evaluate(self, network: PolicyNetwork) -> np.ndarray:
        allocations = greedy_allocations(
            network, self.eval_graphs, self.eval_batch, self.eval_problems
        )
        costs = self.rewards.costs(self.eval_problems, allocations)
        return np.array([c[0] for c in costs])

    def maybe_replace_baseline(self) -> dict[str, Any]:
        """Algorithm 1 lines 13-15, with a significance test."""
        return self.baseline.maybe_replace(self.network)

    # ---------------------------------------------------------------- steps
    def _draw(self, count: int, sizes: np.ndarray) -> np.ndarray:
        if self.curriculum is not None:
            return self.curriculum.draw(self.rng, sizes, self.step)
        size = min(self.config.imitation_batch_size, count)
        return self.rng.choice(count, size=size, replace=False)

    def imitation_step(self) -> dict:
        """Cross-entropy on every decoding round against teacher labels matched to that round's
        prediction within each shared depot (training.imitation); with a charge dataset, also
        the sector head's error on the balanced sweep's charges. One forward pass: labelled
        instances first, then the charge instances."""
        graphs, labels = [], np.zeros(0, dtype=np.int64)
        problems: list[Problem] = []
        if self.teacher_items is not None:
            picked = self._draw(len(self.teacher_items), self.teacher_sizes)
            problems = [self.teacher_items[i][0] for i in picked]
            graphs = [normalize(p) for p in problems]
            labels = np.concatenate([self.teacher_items[i][1] for i in picked])
        elif self.charge_items is None:
            problems = draw_instances(self.rng, self.config, self.config.imitation_batch_size)
            graphs = [normalize(p) for p in problems]
            labels = np.concatenate([teacher_labels(g) for g in graphs])
        charge_graphs, charge_target = [], np.zeros(0)
        charge_problems: list[Problem] = []
        if self.charge_items is not None:
            picked = self._draw(len(self.charge_items), self.charge_sizes)
            charge_problems = [self.charge_items[i][0] for i in picked]
            charge_graphs = [normalize(p) for p in charge_problems]
            charge_target = centred_log(
                np.concatenate([self.charge_items[i][1] for i in picked]),
                [g.num_tasks for g in charge_graphs],
            )
            orders = [sweep_order(g) for g in charge_graphs]
        batch = self._batch(graphs + charge_graphs, problems + charge_problems)
        outputs = self.model(batch)
        record: dict[str, Any] = {"phase": "imitation"}
        terms = []
        if len(labels):
            loss, accuracies = matched_loss(outputs.rounds, labels, batch)
            terms.append(loss)
            record.update(
                allocation_loss=float(loss.detach()),
                accuracy=accuracies[-1],
                accuracy_first_round=accuracies[0],
            )
        if len(charge_target):
            assert outputs.log_charge is not None
            loss, cut_error = charge_loss(
                outputs.log_charge,
                charge_target,
                len(labels),
                orders,
                [g.num_robots for g in charge_graphs],
            )
            terms.append(self.config.charge_loss_weight * loss)
            record.update(charge_loss=float(loss.detach()), cut_error_sectors=cut_error)
        total = torch.stack(terms).sum()
        self._apply(total)
        record.update(
            loss=float(total.detach()),
            tasks=int(batch.task_nodes.shape[0]),
            largest_n=int(max(batch.num_tasks)),
        )
        return record

    def reinforce_step(self) -> dict:
        config = self.config
        largest = self.curriculum.largest_n(self.step) if self.curriculum is not None else None
        problems = draw_instances(self.rng, config, config.batch_size, largest)
        graphs = [normalize(p) for p in problems]
        batch = self._batch(graphs, problems)
        outputs = self.model(batch)
        log_probs = outputs.log_probs
        choices = sample(log_probs.detach(), config.samples, self.sampler)  # (K, T)
        sample_blocks = [b.numpy() for b in split_by_instance(choices, graphs)]
        if outputs.log_charge is None:
            per_task = log_probs.gather(1, choices.T)  # (T, K)
        else:
            # With a sector head a task's action is its depot (the sectors then pick the robot
            # within it), and each sample cuts the sectors with noisy charges: a Gaussian
            # policy on the log-charges, whose log-likelihood enters REINFORCE beside it.
            # The charges' noise is per task or smooth along the sweep (``exploration``).
            per_task = depot_log_probs(log_probs, choices, batch)
            mean = outputs.log_charge
            if config.charge_noise_modes:
                charges = angular_noise(
                    mean,
                    graphs,
                    config.samples,
                    config.charge_noise,
                    config.charge_noise_modes,
                    self.sampler,
                )
            else:
                charges = per_task_noise(mean, config.samples, config.charge_noise, self.sampler)
            per_task = per_task + charges.surrogate.T
            charge_blocks = split_by_instance(charges.drawn, graphs)
            # a fleet's samples are cut and handed to robots as the served decoder does
            fleets = fleet_estimates(problems)
            masks = split_by_instance(batch.task_allowed.T, graphs)
            probabilities = split_by_instance(log_probs.detach().T, graphs)
            sample_blocks = [
                np.stack(
                    [
                        compatible(
                            fleet_cut(row, c.numpy(), g, fleet),
                            mask.T[:, : g.num_robots].numpy(),
                            lp.T,
                            g,
                        )
                        for row, c in zip(block, cuts)
                    ]
                )
                for block, cuts, g, mask, lp, fleet in zip(
                    sample_blocks, charge_blocks, graphs, masks, probabilities, fleets
                )
            ]
        # A shipment's delivery node goes where its pickup goes (``heuristics.shipments``):
        # its own action does not change the reward, so it stays out of the likelihood.
        acting = np.concatenate([p.constraints.role != 2 for p in problems])
        if not acting.all():
            per_task = per_task * torch.from_numpy(acting.astype(np.float32))[:, None]
        baseline_blocks = self.baseline.allocations(graphs, batch, problems)  # same batch
        costs = self.rewards.costs(problems, sample_blocks)
        baseline_costs = self.rewards.costs(problems, baseline_blocks)
        advantages = []
        for cost, base in zip(costs, baseline_costs):
            b = max(float(base[0]), 1e-9)
            advantages.append((b - cost) / b)  # eq. 28: relative advantage, positive = better
        advantage = torch.from_numpy(np.stack(advantages)).float()  # (B, K)
        if config.centre_advantages:
            advantage = advantage - advantage.mean(dim=1, keepdim=True)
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
            "advantage": float(np.mean(advantages)),
        }

    def _apply(self, loss: torch.Tensor) -> None:
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.config.fleet_weights_only:
            freeze_paper_weights(self.network)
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
        if self.step < end:
            self.training_hardware = None  # the steps from here on run on this machine
        with open(log_path, "a") as log:
            while self.step < end:
                started = time.perf_counter()
                if self.step == config.imitation_steps:
                    for group in self.optimizer.param_groups:
                        group["lr"] = config.learning_rate
                    # The imitation model is where the bootstrapped baseline starts (line 1).
                    self.baseline.reset_to(self.network)
                if self.step < config.imitation_steps:
                    for group in self.optimizer.param_groups:
                        group["lr"] = config.imitation_lr_at(self.step)
                    record = self.imitation_step()
                else:
                    record = self.reinforce_step()
                self.step += 1
                self.wall_time += time.perf_counter() - started
                # wall_time_s counts training steps only; an evaluation logs its own seconds
                evaluated = time.perf_counter()
                if self.step > config.imitation_steps and self.step % config.eval_every == 0:
                    record.update(self.maybe_replace_baseline())
                elif self.step == config.imitation_steps or self.step % config.eval_every == 0:
                    record.update({"eval_cost": float(self.evaluate(self.network).mean())})
                if "eval_cost" in record:
                    record["eval_s"] = round(time.perf_counter() - evaluated, 4)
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

        network, card = load_network(directory)
        if network.config != self.network.config:
            raise ValueError("the checkpoint's architecture differs from the run's")
        self.network.load_state_dict(network.state_dict())
        self.baseline.reset_to(network)
        self.started_from = lineage(card)

    # ---------------------------------------------------------------- persistence
    def save_state(self) -> None:
        save_run_state(self)

    @classmethod
    def resume(cls, run_dir: str | Path, quiet: bool = False, **overrides: Any) -> Trainer:
        config_data = {**read_run_config(run_dir), **overrides}
        trainer = cls(TrainConfig.from_dict(config_data), run_dir, quiet=quiet)
        load_run_state(trainer)
        return trainer

    def best_network(self) -> PolicyNetwork:
        """The current model or the REINFORCE baseline, whichever is better on the eval set."""
        if self.step <= self.config.imitation_steps:
            return self.network
        return self.baseline.better_of(self.network)

    def export(
        self,
        directory: str | Path,
        evaluation: dict[str, Any] | None = None,
        network: PolicyNetwork | None = None,
    ) -> dict[str, Any]:
        """The served checkpoint (by default the better of current and baseline model)."""
        network = network if network is not None else self.best_network()
        return export_checkpoint(self, directory, network, evaluation)

    def close(self) -> None:
        self.rewards.close()
