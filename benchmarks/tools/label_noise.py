"""How much a partition's boundary errors cost: the search's allocations of large teacher
instances with a share of their tasks relabelled to the robot of one of their 6 nearest tasks.

    .venv/bin/python benchmarks/tools/label_noise.py TEACHER_DIR [COUNT]

TEACHER_DIR: shards of `python -m service.training.teacher ... search`. Prints, per single-depot
instance with n >= 700: the sweep + LKH, the teacher's allocation + LKH, and the teacher's with
2 / 5 / 10 / 20 % of the tasks relabelled (seeded), all mean max tour lengths.
"""

from __future__ import annotations

import sys

import numpy as np


def main() -> int:
    from service.heuristics.allocators import default_allocation
    from service.routing.lkh import LKHSolver
    from service.routing.protocol import route_assignment
    from service.training.teacher import load_refined_dataset

    count = int(sys.argv[2]) if len(sys.argv) > 2 else 4
    items = [
        (p, labels)
        for p, labels in load_refined_dataset(sys.argv[1])
        if p.num_tasks >= 700 and len(np.unique(p.depots, axis=0)) == 1
    ][:count]
    solver = LKHSolver()
    rng = np.random.default_rng(0)
    print("n, m | sweep | teacher | relabelled 2 % | 5 % | 10 % | 20 %")
    for problem, labels in items:
        points = problem.tasks
        gaps = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(gaps, np.inf)
        nearest = np.argsort(gaps, axis=1)[:, :6]
        row = [
            route_assignment(problem, default_allocation(problem), solver).makespan(problem),
            route_assignment(problem, labels, solver).makespan(problem),
        ]
        for share in (0.02, 0.05, 0.1, 0.2):
            noisy = labels.copy()
            flip = rng.random(len(labels)) < share
            noisy[flip] = labels[nearest[flip, rng.integers(0, 6, int(flip.sum()))]]
            row.append(route_assignment(problem, noisy, solver).makespan(problem))
        print(f"{problem.num_tasks}, {problem.num_robots} | " + " | ".join(f"{v:.3f}" for v in row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
