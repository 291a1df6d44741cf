"""A quick probe of a policy during development: its greedy allocation + LKH against the
sweep / nearest depot + LKH on the first K instances of benchmark sets.

    .venv/bin/python benchmarks/tools/policy_probe.py RUN_OR_CHECKPOINT SETS [K] [ROUNDS]

RUN_OR_CHECKPOINT: a training run directory (its latest state: ``state.json`` and
``state.safetensors``) or a checkpoint directory (``card.json``). SETS: comma-separated
`gnpn bench` set names, or ``val:NxM`` (single depot, uniform), ``val:NxM:multi``,
``val:NxM:mixed`` or ``val:NxM:clustered`` for seeded validation instances that no benchmark
uses (seed VALIDATION_SEED): choosing between snapshots of a run on the benchmark's own
instances would select on the test set. ROUNDS: comma-separated
equity-round counts to try; a trailing ``n`` decodes without the sector head, a trailing ``a``
with the served decoder's arbiter between the sectors and the rounds (e.g. ``2,2n,2a``); by
default the served decoder (``GnpnPolicy.propose``).
Prints, per set, the baseline's mean max tour and each variant's, with the ratio and the mean
policy time. Not a benchmark (few instances, no validation report): the tables of record come
from `gnpn bench` (docs/benchmarks.md).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import torch

#: Seed of the ``val:`` instances (disjoint from the benchmark's and the trainer's seeds).
VALIDATION_SEED = 20_261_299


def problems_of(name: str, count: int) -> list:
    from service.bench.instances import select_sets
    from service.core.generators import Fleet, TaskLayout, instance_set

    if name.startswith("val:"):
        size, _, kind = name[4:].partition(":")
        n, m = (int(v) for v in size.split("x"))
        if kind == "clustered":
            return instance_set(n, m, count, VALIDATION_SEED, layout=TaskLayout.CLUSTERED)
        return instance_set(n, m, count, VALIDATION_SEED, fleet=Fleet(kind or "single"))
    return select_sets(name)[0].problems()[:count]


def load(path: Path):
    from service.policy.checkpoint import load_network
    from service.training.run_state import load_run_network

    return load_network(path)[0] if (path / "card.json").exists() else load_run_network(path)


def main() -> int:
    from service.core.normalize import normalize
    from service.core.objective import Objective
    from service.heuristics.allocators import default_allocation
    from service.policy.decoding import decode_greedy
    from service.policy.features import build_batch
    from service.policy.policy import GnpnPolicy
    from service.routing.lkh import LKHSolver
    from service.routing.protocol import route_assignment

    torch.set_num_threads(1)
    network = load(Path(sys.argv[1]))
    served = GnpnPolicy(network, {"version": "probe"})
    count = int(sys.argv[3]) if len(sys.argv) > 3 else 8
    variants = [("", "a")]  # the served decoder
    if len(sys.argv) > 4:
        texts = sys.argv[4].split(",")
        variants = [(v.rstrip("na"), v[-1] if v[-1] in "na" else "") for v in texts]
    solver = LKHSolver()
    for name in sys.argv[2].split(","):
        problems = problems_of(name, count)
        base = np.mean(
            [route_assignment(p, default_allocation(p), solver).makespan(p) for p in problems]
        )
        line = f"{name:18s} baseline {base:.3f}"
        for count_text, mode in variants:
            rounds = int(count_text) if count_text else network.config.rounds
            lengths, seconds = [], 0.0
            for problem in problems:
                graph = normalize(problem)
                began = time.perf_counter()
                if mode == "a" and not count_text:
                    [allocation] = served.propose(problem, 0, 0)
                else:
                    with torch.inference_mode():
                        out = network(build_batch([graph], network.config.neighbours), rounds)
                    charge = None if mode == "n" else out.log_charge
                    arbiter = Objective() if mode == "a" else None
                    [allocation] = decode_greedy(out.log_probs, charge, [graph], arbiter)
                seconds += time.perf_counter() - began
                lengths.append(route_assignment(problem, allocation, solver).makespan(problem))
            label = f"rounds={rounds}" + {"n": ", no sectors", "a": ", arbiter", "": ""}[mode]
            label += ", served" if mode == "a" and not count_text else ""
            mean = float(np.mean(lengths))
            per_instance_ms = seconds / len(problems) * 1e3
            line += f" | {label}: {mean:.3f} ({mean / base:.3f}x, {per_instance_ms:.1f} ms)"
        print(line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
