"""Warm start by imitation: labels from a non-learned allocator in the canonical frame.

Why the canonical frame: with a shared depot the robots are interchangeable, and only their
tokens (eq. 18) tell them apart. Running the sweep on the *normalized* coordinates makes
"sector k goes to robot k" a function of the network's input (the frame fixes where the
sweep starts and its direction), so the labels are learnable. With one depot per robot the
nearest-depot allocator is already a function of the input.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.normalize import NormalizedGraph
from ..core.problem import Problem
from ..heuristics.allocators import default_allocation
from ..policy.features import canonical_problem


def teacher_labels(graph: NormalizedGraph) -> np.ndarray:
    """Robot index per task from the sweep / nearest-depot allocator in the canonical frame."""
    return default_allocation(canonical_problem(graph))


# --------------------------------------------------------------------------- refined teacher
# A stronger teacher than the sweep: allocations improved by the time-boxed search
# (service.search). Robots that share a depot are interchangeable, so these labels are
# imitated through a matching of robot labels against the prediction (training.imitation),
# never through a fixed relabelling.


def _refine_job(job):
    seed, n, m, fleet, time_limit_ms, *rest = job
    layout = rest[0] if rest else "uniform"
    from ..core.generators import random_problem
    from ..factory import build_solver
    from ..solver import SolveOptions

    rng = np.random.default_rng(seed)
    problem = random_problem(rng, n, m, fleet, layout)
    solver = build_solver("baseline")
    result = solver.solve(problem, SolveOptions(time_limit_ms=time_limit_ms, seed=seed))
    return problem.depots, problem.tasks, result.solution.assignment(problem.num_tasks)


@dataclass(frozen=True)
class TeacherSpec:
    """What the curriculum teacher draws: sizes log-uniform in ``[n_min, n_max]`` (as many
    instances per doubling of n), fleets up to ``m_max`` robots (at most one per 5 tasks above
    5 robots, so a robot has tasks to balance), a share of clustered maps, and a search time
    that grows with n (``ms_per_task`` x n within ``[min_ms, max_ms]``): 1 s of search is
    3-5 % better than the fast path at n <= 200 and far more at n >= 500."""

    n_min: int = 20
    n_max: int = 1000
    m_min: int = 2
    m_max: int = 20
    fleet_weights: tuple[float, float, float] = (0.5, 0.25, 0.25)
    clustered_share: float = 0.2
    ms_per_task: float = 4.0
    min_ms: int = 300
    max_ms: int = 4000

    def __post_init__(self) -> None:
        if not (1 <= self.n_min <= self.n_max and 1 <= self.m_min <= self.m_max):
            raise ValueError("need 1 <= n_min <= n_max and 1 <= m_min <= m_max")
        if not (0.0 <= self.clustered_share <= 1.0):
            raise ValueError("clustered_share must be in [0, 1]")
        if not (0 < self.min_ms <= self.max_ms and self.ms_per_task > 0):
            raise ValueError("need 0 < min_ms <= max_ms and ms_per_task > 0")
        if len(self.fleet_weights) != 3 or abs(sum(self.fleet_weights) - 1.0) > 1e-9:
            raise ValueError("fleet_weights must be 3 weights summing to 1")

    def job(self, seed: int, index: int) -> tuple:
        """Instance ``index``'s job; it depends only on ``seed`` and ``index`` (resumable)."""
        rng = np.random.default_rng([seed, index])
        n = int(round(np.exp(rng.uniform(np.log(self.n_min), np.log(self.n_max)))))
        m_top = max(self.m_min, min(self.m_max, max(5, n // 5)))
        m = int(rng.integers(self.m_min, m_top + 1))
        fleet = ("single", "multi", "mixed")[int(rng.choice(3, p=np.asarray(self.fleet_weights)))]
        layout = "clustered" if rng.random() < self.clustered_share else "uniform"
        time_ms = int(min(self.max_ms, max(self.min_ms, self.ms_per_task * n)))
        return (int(rng.integers(2**31)), n, m, fleet, time_ms, layout)


def _save_items(path: Path, results: list, field: str = "labels") -> None:
    arrays: dict[str, np.ndarray] = {
        "depots": np.concatenate([r[0] for r in results]),
        "tasks": np.concatenate([r[1] for r in results]),
        field: np.concatenate([r[2] for r in results]),
        "robot_counts": np.array([len(r[0]) for r in results]),
        "task_counts": np.array([len(r[1]) for r in results]),
    }
    np.savez_compressed(path, **arrays)  # type: ignore[arg-type]


#: Rounds of the balanced sweep behind the charge targets (more than the search's start: the
#: targets are computed once, offline).
CHARGE_ROUNDS = 16


def _charge_job(job):
    """The balanced sweep's charges of one single-depot instance (targets of the sector head)."""
    seed, n, m, _, _, layout = job
    from ..core.generators import random_problem
    from ..routing.lkh import LKHSolver
    from ..search.starts import balanced_charges

    problem = random_problem(np.random.default_rng(seed), n, m, "single", layout)
    found = balanced_charges(problem, LKHSolver(), float("inf"), CHARGE_ROUNDS)
    charges = found[1] if found is not None else np.ones(n)
    return problem.depots, problem.tasks, charges


def generate_teacher_shards(
    directory,
    count: int,
    seed: int,
    spec: TeacherSpec,
    workers: int = 1,
    shard_size: int = 50,
    kind: str = "search",
) -> int:
    """Teach ``count`` instances of ``spec`` into ``directory/shard-KKKK.npz`` files of
    ``shard_size`` each. ``kind`` "search": the search's allocation (``labels``); "charges":
    the balanced sweep's per-task charges of single-depot instances (``charges``). Shards
    already on disk are kept, so an interrupted run resumes."""
    import multiprocessing

    jobs_of = {"search": (_refine_job, "labels"), "charges": (_charge_job, "charges")}
    if kind not in jobs_of:
        raise ValueError(f"kind must be one of {sorted(jobs_of)}")
    work, field = jobs_of[kind]
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    context = multiprocessing.get_context("spawn")
    written = 0
    with context.Pool(workers) as pool:
        for first in range(0, count, shard_size):
            path = directory / f"shard-{first // shard_size:04d}.npz"
            if path.exists():
                continue
            jobs = [spec.job(seed, k) for k in range(first, min(count, first + shard_size))]
            _save_items(path, pool.map(work, jobs, chunksize=1), field)
            written += len(jobs)
            print(f"{path.name}: {len(jobs)} instances", flush=True)
    return written


def _shard_paths(path) -> list[Path]:
    path = Path(path)
    return sorted(path.glob("shard-*.npz")) if path.is_dir() else [path]


def _load_shards(path, field: str) -> list[tuple[Problem, np.ndarray]]:
    items: list[tuple[Problem, np.ndarray]] = []
    for shard in _shard_paths(path):
        with np.load(shard, allow_pickle=False) as data:
            robot_ends = np.cumsum(data["robot_counts"])
            task_ends = np.cumsum(data["task_counts"])
            depots = np.split(data["depots"], robot_ends[:-1])
            tasks = np.split(data["tasks"], task_ends[:-1])
            values = np.split(data[field], task_ends[:-1])
        items.extend((Problem(d, t), np.asarray(v)) for d, t, v in zip(depots, tasks, values))
    return items


def load_refined_dataset(path) -> list[tuple[Problem, np.ndarray]]:
    """The instances and their refined allocations, from one .npz or a directory of shards
    (loaded without pickle); labels are the search's robot indices, unmatched."""
    return [(p, v.astype(np.int64)) for p, v in _load_shards(path, "labels")]


def load_charge_dataset(path) -> list[tuple[Problem, np.ndarray]]:
    """Single-depot instances and the balanced sweep's per-task charges (mean 1)."""
    return [(p, v.astype(np.float64)) for p, v in _load_shards(path, "charges")]


def main() -> None:
    """python -m service.training.teacher OUT_DIR COUNT SEED [WORKERS [KIND]]: curriculum
    shards (KIND: search, the default, or charges)."""
    import sys

    out, count, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    workers = int(sys.argv[4]) if len(sys.argv) > 4 else 1
    kind = sys.argv[5] if len(sys.argv) > 5 else "search"
    spec = TeacherSpec(fleet_weights=(1.0, 0.0, 0.0)) if kind == "charges" else TeacherSpec()
    generate_teacher_shards(out, count, seed, spec, workers=workers, kind=kind)


if __name__ == "__main__":
    main()
