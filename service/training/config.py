"""The training run's parameters: one frozen dataclass that checks every value it is given.

A run's config is stored in its state (``run_state``) and in the exported card, so a resumed
run and a reader of the card see exactly what was trained.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from ..core.errors import InvalidParameterError
from ..core.params_file import read_toml
from ..policy.decoding import SAMPLE_CHARGE_NOISE
from ..policy.network import PolicyConfig
from .curriculum import Curriculum


def _is_real(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _require_int(name: str, value: object, minimum: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise InvalidParameterError(f"{name} must be an int >= {minimum}, got {value!r}")


@dataclass(frozen=True)
class TrainConfig:
    seed: int = 1
    n_min: int = 20
    n_max: int = 120
    m_min: int = 2
    m_max: int = 10
    fleet_weights: tuple[float, float, float] = (0.5, 0.25, 0.25)  # single, multi, mixed
    # REINFORCE's (and the evaluation set's) sizes: empty = n ~ U[n_min, n_max] and
    # m ~ U[m_min, m_max]; otherwise (n, m) drawn uniformly from these pairs, so that a run
    # can weight the sizes it is judged on instead of spending most tasks at the largest n.
    sizes: tuple[tuple[int, int], ...] = ()
    # Instance families (``training.families``) with their weights: empty = the paper's
    # problem only (``fleet_weights``, ``clustered_fraction``); otherwise each instance's family
    # is drawn by weight and built by ``families.family_problem``.
    families: tuple[tuple[str, float], ...] = ()
    # Train only the weights of the fleet inputs (the input projection's fleet columns and the
    # leg weights): on the paper's problem those inputs are all zero, so the network then
    # decodes it exactly as the checkpoint it started from, whatever the run learns.
    fleet_weights_only: bool = False
    # Share of the instances whose tasks are clustered (TaskLayout.CLUSTERED), the rest uniform.
    clustered_fraction: float = 0.0
    batch_size: int = 16  # instances per step (per process under torchrun)
    samples: int = 8  # K sampled allocations per instance
    imitation_steps: int = 1000
    imitation_batch_size: int = 32
    imitation_lr: float = 1e-3
    # Cosine decay of the imitation learning rate to this value at the last imitation step
    # (None: constant). Without it the sector head's cuts at n = 1000 swung by 10-15 % from one
    # save to the next at 1e-3 (single-instance batches at that size).
    imitation_lr_end: float | None = None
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
    # REINFORCE's noise on the sector head's log-charges (training.exploration): its spread,
    # and 0 for independent noise per task or K > 0 for the first K Fourier modes along the sweep
    charge_noise: float = SAMPLE_CHARGE_NOISE
    charge_noise_modes: int = 0
    # Subtract each instance's mean advantage over its K samples from eq. 28's (POMO's shared
    # baseline on top of the greedy one): what is left is which samples beat their siblings,
    # not whether sampling beats greedy decoding, which the noise decides more than the policy.
    centre_advantages: bool = False
    # Imitation teacher: "" = the sweep / nearest-depot allocator on freshly drawn instances;
    # otherwise an .npz of search-refined allocations (service.training.teacher).
    teacher_dataset: str = ""
    # Curriculum over the teacher's instance sizes: (first_step, largest_n) stages; empty =
    # every size from the start. With stages, a batch is filled to imitation_task_budget tasks
    # (at most imitation_batch_size instances).
    # Charges of the balanced sweep (service.training.teacher, kind "charges") for the sector
    # head, weighted by charge_loss_weight against the allocation loss.
    charge_dataset: str = ""
    charge_loss_weight: float = 1.0
    curriculum: tuple[tuple[int, int], ...] = ()
    imitation_task_budget: int = 2000
    architecture: PolicyConfig = field(default_factory=PolicyConfig)

    def __post_init__(self) -> None:
        positive = (
            "n_min",
            "m_min",
            "batch_size",
            "samples",
            "imitation_batch_size",
            "eval_every",
            "eval_instances",
            "save_every",
            "imitation_task_budget",
        )
        for name in positive:
            _require_int(name, getattr(self, name), minimum=1)
        for name in (
            "seed",
            "imitation_steps",
            "rl_steps",
            "reward_workers",
            "eval_seed",
            "charge_noise_modes",
        ):
            _require_int(name, getattr(self, name), minimum=0)
        if self.n_max < self.n_min or self.m_max < self.m_min:
            raise InvalidParameterError("n_max must be >= n_min and m_max >= m_min")
        if self.eval_instances < 2:
            raise InvalidParameterError("eval_instances must be >= 2 (the paired t-test)")
        weights = self.fleet_weights
        if (
            len(weights) != 3
            or not all(_is_real(w) and math.isfinite(w) and w >= 0 for w in weights)
            or sum(weights) <= 0
            or not math.isclose(sum(weights), 1.0, rel_tol=1e-9)
        ):
            raise InvalidParameterError(
                f"fleet_weights must be 3 non-negative numbers summing to 1, got {weights!r}"
            )
        for name in (
            "imitation_lr",
            "learning_rate",
            "grad_clip",
            "charge_loss_weight",
            "charge_noise",
        ):
            value = getattr(self, name)
            if not (_is_real(value) and math.isfinite(value) and value > 0):
                raise InvalidParameterError(f"{name} must be a finite number > 0, got {value!r}")
        if not (_is_real(self.makespan_weight) and 0.0 <= self.makespan_weight <= 1.0):
            raise InvalidParameterError("makespan_weight must be in [0, 1]")
        if not (_is_real(self.significance) and 0.0 < self.significance < 1.0):
            raise InvalidParameterError("significance must be in (0, 1)")
        if self.imitation_lr_end is not None and not (
            _is_real(self.imitation_lr_end)
            and math.isfinite(self.imitation_lr_end)
            and 0 < self.imitation_lr_end <= self.imitation_lr
        ):
            raise InvalidParameterError("imitation_lr_end must be in (0, imitation_lr]")
        if self.lkh_max_trials is not None:
            _require_int("lkh_max_trials", self.lkh_max_trials, minimum=1)
        if self.curriculum:
            self.make_curriculum()  # raises on malformed stages
        for pair in self.sizes:
            if (
                len(pair) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in pair)
                or pair[0] < 1
                or pair[1] < 1
            ):
                raise InvalidParameterError(f"a size is (n >= 1, m >= 1), got {pair!r}")
        from .families import FAMILIES

        for entry in self.families:
            if (
                len(entry) != 2
                or entry[0] not in FAMILIES
                or not (_is_real(entry[1]) and math.isfinite(entry[1]) and entry[1] > 0)
            ):
                raise InvalidParameterError(
                    f"a family is (name in {FAMILIES}, weight > 0), got {entry!r}"
                )
        if not isinstance(self.fleet_weights_only, bool):
            raise InvalidParameterError("fleet_weights_only must be true or false")
        if self.fleet_weights_only and not self.architecture.fleet_inputs:
            raise InvalidParameterError("fleet_weights_only needs fleet_inputs")
        if not isinstance(self.centre_advantages, bool):
            raise InvalidParameterError("centre_advantages must be true or false")
        if not (_is_real(self.clustered_fraction) and 0.0 <= self.clustered_fraction <= 1.0):
            raise InvalidParameterError("clustered_fraction must be in [0, 1]")
        if not isinstance(self.architecture, PolicyConfig):
            raise InvalidParameterError("architecture must be a PolicyConfig")

    def imitation_lr_at(self, step: int) -> float:
        """The imitation learning rate of ``step`` (0-based): constant, or cosine-decayed."""
        if self.imitation_lr_end is None or self.imitation_steps <= 1:
            return self.imitation_lr
        progress = min(1.0, step / (self.imitation_steps - 1))
        span = self.imitation_lr - self.imitation_lr_end
        return self.imitation_lr_end + 0.5 * span * (1.0 + math.cos(math.pi * progress))

    def make_curriculum(self) -> Curriculum | None:
        if not self.curriculum:
            return None
        for stage in self.curriculum:
            if len(stage) != 2 or not all(isinstance(v, int) for v in stage):
                raise InvalidParameterError(f"a curriculum stage is (step, n), got {stage!r}")
        return Curriculum(
            tuple(self.curriculum), self.imitation_task_budget, self.imitation_batch_size
        )

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["architecture"] = self.architecture.to_dict()
        return data

    def evaluation_key(self) -> tuple[Any, ...]:
        """What the evaluation set (``trainer.evaluation_set``) is drawn from: two configs with
        the same key evaluate on the same instances."""
        return (
            self.eval_seed,
            self.eval_instances,
            self.n_min,
            self.n_max,
            self.m_min,
            self.m_max,
            self.fleet_weights,
            self.sizes,
            self.clustered_fraction,
            self.families,
        )

    @staticmethod
    def toml_fields(path: str | Path) -> dict[str, Any]:
        """The fields a TOML file sets (top-level keys, ``[architecture]`` as a table); unknown
        names are refused."""
        data = read_toml(path, "training config")
        unknown = sorted(set(data) - {f.name for f in fields(TrainConfig)})
        if unknown:
            raise InvalidParameterError(f"unknown training parameters {unknown}")
        return dict(data)

    @classmethod
    def from_toml(cls, path: str | Path) -> TrainConfig:
        """A config from a TOML file: its fields over the defaults."""
        data = cls.toml_fields(path)
        defaults = cls().to_dict()
        architecture = {**defaults["architecture"], **data.get("architecture", {})}
        return cls.from_dict({**defaults, **data, "architecture": architecture})

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        data = dict(data)
        data["architecture"] = PolicyConfig.from_dict(data["architecture"])
        data["fleet_weights"] = tuple(data["fleet_weights"])
        data["curriculum"] = tuple(tuple(stage) for stage in data.get("curriculum", ()))
        data["sizes"] = tuple(tuple(pair) for pair in data.get("sizes", ()))
        data["families"] = tuple(tuple(entry) for entry in data.get("families", ()))
        return cls(**data)
