"""Warm start by imitation: labels from a non-learned allocator in the canonical frame.

Why the canonical frame: with a shared depot the robots are interchangeable, and only their
tokens (eq. 18) tell them apart. Running the sweep on the *normalized* coordinates makes
"sector k goes to robot k" a function of the network's input (the frame fixes where the
sweep starts and its direction), so the labels are learnable. With one depot per robot the
nearest-depot allocator is already a function of the input.
"""

from __future__ import annotations

import numpy as np

from ..core.normalize import NormalizedGraph
from ..core.problem import Problem
from ..heuristics.allocators import default_allocation


def canonical_problem(graph: NormalizedGraph) -> Problem:
    points = graph.canonical_points
    return Problem(points[graph.num_tasks :], points[: graph.num_tasks])


def teacher_labels(graph: NormalizedGraph) -> np.ndarray:
    """Robot index per task from the sweep / nearest-depot allocator in the canonical frame."""
    return default_allocation(canonical_problem(graph))


# --------------------------------------------------------------------------- refined teacher
# A stronger warm start than the sweep: allocations improved by the time-boxed search
# (service.search), imitated in the canonical frame. Robots that share a depot are
# interchangeable, so a refined solution's robots are first relabelled the way the sweep
# numbers its sectors (counter-clockwise from the widest empty angle), which makes the
# labels a function of the network's input again.


def relabel_like_sweep(graph: NormalizedGraph, assignment: np.ndarray) -> np.ndarray:
    """Permute robots within each shared depot so route k is the k-th counter-clockwise."""
    problem = canonical_problem(graph)
    labels = np.asarray(assignment, dtype=np.int64).copy()
    locations, inverse = np.unique(problem.depots, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    for group, centre in enumerate(locations):
        robots = np.flatnonzero(inverse == group)
        if len(robots) < 2:
            continue
        mine = np.isin(labels, robots)
        if not mine.any():
            continue
        delta = problem.tasks[mine] - centre
        angles = np.arctan2(delta[:, 1], delta[:, 0])
        ordered = np.sort(angles)
        gaps = np.diff(np.concatenate([ordered, ordered[:1] + 2 * np.pi]))
        widest = int(np.argmax(gaps))
        start = ordered[(widest + 1) % len(ordered)]
        relative = np.mod(angles - start, 2 * np.pi)  # 0 at the first task after the gap
        key = []
        for robot in robots:
            taken = labels[mine] == robot
            key.append(relative[taken].mean() if taken.any() else np.inf)
        order = robots[np.argsort(key, kind="stable")]  # routes sorted by mean angle
        mapping = {int(old): int(new) for old, new in zip(order, robots)}
        labels[mine] = [mapping[int(r)] for r in labels[mine]]
    return labels


def _refine_job(job):
    seed, n, m, fleet, time_limit_ms = job
    from ..core.generators import random_problem
    from ..factory import build_solver
    from ..solver import SolveOptions

    rng = np.random.default_rng(seed)
    problem = random_problem(rng, n, m, fleet)
    solver = build_solver("baseline")
    result = solver.solve(problem, SolveOptions(time_limit_ms=time_limit_ms, seed=seed))
    return problem.depots, problem.tasks, result.solution.assignment(problem.num_tasks)


def generate_refined_dataset(
    path,
    count: int,
    seed: int,
    n_range: tuple[int, int],
    m_range: tuple[int, int],
    fleet_weights=(0.5, 0.25, 0.25),
    time_limit_ms: int = 300,
    workers: int = 1,
) -> int:
    """Draw ``count`` instances, refine each, save them (npz, no pickle) for imitation."""
    import multiprocessing

    from tqdm import tqdm

    rng = np.random.default_rng(seed)
    fleets = ("single", "multi", "mixed")
    jobs = [
        (
            int(rng.integers(2**31)),
            int(rng.integers(n_range[0], n_range[1] + 1)),
            int(rng.integers(m_range[0], m_range[1] + 1)),
            fleets[int(rng.choice(3, p=np.asarray(fleet_weights)))],
            time_limit_ms,
        )
        for _ in range(count)
    ]
    context = multiprocessing.get_context("spawn")
    with context.Pool(workers) as pool:
        results = list(tqdm(pool.imap(_refine_job, jobs), total=count, desc="teacher"))
    depots = [r[0] for r in results]
    tasks = [r[1] for r in results]
    labels = [r[2] for r in results]
    np.savez_compressed(
        path,
        depots=np.concatenate(depots),
        tasks=np.concatenate(tasks),
        labels=np.concatenate(labels),
        robot_counts=np.array([len(d) for d in depots]),
        task_counts=np.array([len(t) for t in tasks]),
    )
    return count


def load_refined_dataset(path) -> list[tuple[Problem, np.ndarray]]:
    """The instances and their relabelled refined allocations (loaded without pickle)."""
    from ..core.normalize import normalize

    with np.load(path, allow_pickle=False) as data:
        robot_ends = np.cumsum(data["robot_counts"])
        task_ends = np.cumsum(data["task_counts"])
        depots = np.split(data["depots"], robot_ends[:-1])
        tasks = np.split(data["tasks"], task_ends[:-1])
        labels = np.split(data["labels"], task_ends[:-1])
    items = []
    for d, t, a in zip(depots, tasks, labels):
        problem = Problem(d, t)
        items.append((problem, relabel_like_sweep(normalize(problem), a)))
    return items


def main() -> None:  # python -m service.training.teacher OUT COUNT SEED [TIME_MS] [WORKERS]
    import sys

    out, count, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    time_ms = int(sys.argv[4]) if len(sys.argv) > 4 else 300
    workers = int(sys.argv[5]) if len(sys.argv) > 5 else 1
    generate_refined_dataset(
        out, count, seed, (20, 120), (2, 10), time_limit_ms=time_ms, workers=workers
    )


if __name__ == "__main__":
    main()
