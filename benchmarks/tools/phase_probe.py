"""How much the arbiter's phases of the sector cut are worth, and how close its judge comes to
choosing by LKH (the development measurements of docs/training-notes.md, "Phases of the sector
cut").

    .venv/bin/python benchmarks/tools/phase_probe.py SETS [K] [PHASES] [--equal-charges]

SETS: comma-separated sets as ``policy_probe.py`` takes them (``val:NxM`` for the seeded
validation instances no benchmark uses). K instances per set (default 48), PHASES phases
(default the served count for n <= 200). The shipped model's candidates are the cut at each
phase and one equity round's argmax; ``--equal-charges`` cuts with equal charges instead, i.e.
the equal-count sweep at the same phases, judged the same way (no network in the cut).

Prints, per set, greedy + LKH / sweep + LKH (lower is better) for: the phase-0 cut alone; the
arbiter with one phase (the cut and the rounds' argmax); the arbiter with PHASES phases; the
same candidates chosen by routing each with LKH (the judge's ceiling); the PHASES cuts judged
without the rounds' argmax. Not a benchmark: the tables of record come from ``gnpn bench``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch
from policy_probe import problems_of


def main() -> int:
    from service.core.normalize import normalize
    from service.core.objective import Objective
    from service.factory import DEFAULT_MODEL_PATH
    from service.heuristics.allocators import default_allocation
    from service.policy.checkpoint import load_network
    from service.policy.decoding import (
        ARBITER_PHASES,
        ARBITER_ROUNDS,
        greedy,
        judged_objectives,
        phased_sector_allocations,
    )
    from service.policy.features import build_batch
    from service.routing.lkh import LKHSolver
    from service.routing.protocol import route_assignment

    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    equal = "--equal-charges" in sys.argv
    if not args:
        print(__doc__)
        return 2
    count = int(args[1]) if len(args) > 1 else 48
    phases = int(args[2]) if len(args) > 2 else ARBITER_PHASES
    torch.set_num_threads(1)
    network = load_network(Path(DEFAULT_MODEL_PATH))[0].eval()
    solver, objective = LKHSolver(), Objective()
    for name in args[0].split(","):
        rows = []
        for problem in problems_of(name, count):
            graph = normalize(problem)
            with torch.inference_mode():
                out = network(build_batch([graph], network.config.neighbours), ARBITER_ROUNDS)
            assert out.log_charge is not None, "the probe needs a network with a sector head"
            argmax = greedy(out.log_probs[:, : problem.num_robots]).numpy()
            charge = np.zeros(problem.num_tasks) if equal else out.log_charge.numpy()
            cuts = phased_sector_allocations(
                argmax, charge, graph, [k / phases for k in range(phases)]
            )
            candidates = [*cuts, argmax]  # phase 0 first, the rounds' argmax last
            judged = judged_objectives(candidates, graph, objective)
            routed = [route_assignment(problem, c, solver).makespan(problem) for c in candidates]
            sweep = route_assignment(problem, default_allocation(problem), solver).makespan(problem)
            one_phase = 0 if judged[-1] >= judged[0] * (1 - 1e-9) else len(candidates) - 1
            rows.append(
                (
                    sweep,
                    routed[0],
                    routed[one_phase],
                    routed[int(np.argmin(judged))],
                    min(routed),
                    routed[int(np.argmin(judged[:-1]))],
                )
            )
        table = np.array(rows)
        base = table[:, 0].mean()
        ratios = table[:, 1:].mean(axis=0) / base
        label = "equal charges" if equal else "learned charges"
        print(
            f"{name:18s} sweep {base:.3f} ({label}, {phases} phases) | phase 0 {ratios[0]:.3f}"
            f" | 1 phase + rounds {ratios[1]:.3f} | {phases} phases + rounds {ratios[2]:.3f}"
            f" | by LKH {ratios[3]:.3f} | {phases} phases alone {ratios[4]:.3f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
