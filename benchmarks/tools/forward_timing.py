"""Where the policy's time goes on one core: graph normalization, the k-NN graph and features,
the network's forward pass and the decoding, per size, shipped model, as served: the forward
with the rounds the service runs (one at a single depot where the arbiter runs, none above)
and the greedy decoding with the arbiter where it runs (n <= 300).

    .venv/bin/python benchmarks/tools/forward_timing.py   # writes forward-timing.md

Medians over seeded uniform single-depot instances (seeds disjoint from the benchmark's), one
torch thread as the service runs it, after a warm-up. Target: forward <= 20 ms at n = 1000.

A second table prices the arbiter paired: ``GnpnPolicy.propose`` (normalization to allocation)
as served, with the arbiter judging one phase only (``GNPN_POLICY_ARBITER_PHASES=1``) and
without it (the sector cut alone, the benchmark's ``gnpn-plain``), called in turn on the same
instances, so that the machine's drift falls on all three alike.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch
from provenance import header, write

SIZES = ((50, 5), (100, 10), (200, 10), (500, 10), (1000, 10), (2000, 20))
REPEATS = 25
#: Sizes, instances and rounds of the paired arbiter table (the arbiter runs up to 300 tasks).
PAIRED_SIZES = ((50, 5), (50, 10), (100, 5), (100, 10), (200, 10), (300, 10))
PAIRED_INSTANCES = 10
PAIRED_ROUNDS = 10


def _median_ms(work, repeats: int = REPEATS) -> float:
    work()
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        work()
        times.append(time.perf_counter() - began)
    return float(np.median(times) * 1e3)


def _stages(policy, problem) -> dict[str, float]:
    from service.core.normalize import normalize
    from service.policy.decoding import decode_greedy
    from service.policy.features import build_batch

    network = policy.network
    k = network.config.neighbours
    graph = normalize(problem)
    batch = build_batch([graph], k)
    rounds = policy.served_rounds(problem, batch)
    arbiter = policy.objective if policy.arbitrates(problem) else None
    with torch.inference_mode():
        outputs = network(batch, rounds)
        return {
            "normalize": _median_ms(lambda: normalize(problem)),
            "features": _median_ms(lambda: build_batch([graph], k)),
            "forward": _median_ms(lambda: network(batch, rounds)),
            "decode": _median_ms(
                lambda: decode_greedy(outputs.log_probs, outputs.log_charge, [graph], arbiter)
            ),
        }


def _paired_rows(policy) -> list[str]:
    """The served ``propose``, the two-candidate arbiter (one phase) and the sector cut alone,
    called in turn on each instance."""
    from service.core import random_problem
    from service.policy.policy import GnpnPolicy

    variants = (
        policy,
        GnpnPolicy(policy.network, policy.card, name="one-phase", arbiter_phases=1),
        policy.without_arbiter(),
    )
    rows = [
        f"| n, m | propose, arbiter ({policy.arbiter_phases} phases) ms | propose, arbiter "
        "(1 phase) ms | propose, sector cut alone ms | cost of the arbiter ms | cost of one "
        "phase ms |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for n, m in PAIRED_SIZES:
        problems = [
            random_problem(np.random.default_rng([11, n, m, i]), n, m)
            for i in range(PAIRED_INSTANCES)
        ]
        times: list[list[float]] = [[] for _ in variants]
        for problem in problems:  # warm-up
            for allocator in variants:
                allocator.propose(problem, 0, 0)
        for _ in range(PAIRED_ROUNDS):
            for problem in problems:
                for allocator, spent in zip(variants, times):
                    began = time.perf_counter()
                    allocator.propose(problem, 0, 0)
                    spent.append(time.perf_counter() - began)
        served, one, alone = (float(np.median(t)) * 1e3 for t in times)
        rows.append(
            f"| {n}, {m} | {served:.2f} | {one:.2f} | {alone:.2f} | {served - alone:+.2f} | "
            f"{one - alone:+.2f} |"
        )
        print(rows[-1], flush=True)
    return rows


def main() -> int:
    from service.core import random_problem
    from service.factory import build_allocator

    torch.set_num_threads(1)
    policy = build_allocator("gnpn")
    network = policy.network  # type: ignore[attr-defined]
    rows = [
        "| n, m | normalize ms | graph + features ms | forward ms | decode ms (arbiter) "
        "| total ms |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    forward_at_1000 = None
    for n, m in SIZES:
        problem = random_problem(np.random.default_rng([7, n, m]), n, m)
        stages = _stages(policy, problem)
        total = sum(stages.values())
        if (n, m) == (1000, 10):
            forward_at_1000 = stages["forward"]
        rows.append(
            f"| {n}, {m} | {stages['normalize']:.2f} | {stages['features']:.2f} | "
            f"{stages['forward']:.2f} | {stages['decode']:.2f} | {total:.2f} |"
        )
        print(rows[-1], flush=True)
    lines = header("The policy's stages on one core", "benchmarks/tools/forward_timing.py")
    lines += [
        f"Architecture: {network.config.to_dict()}. Medians of {REPEATS} runs, one torch thread.",
        "",
    ] + rows
    met = forward_at_1000 is not None and forward_at_1000 <= 20.0
    lines += ["", f"Forward at n = 1000, m = 10: {forward_at_1000:.2f} ms (target <= 20 ms)."]
    lines += [
        "",
        "## The arbiter's cost, paired",
        "",
        f"Medians of {PAIRED_ROUNDS} rounds over {PAIRED_INSTANCES} seeded instances per size, the "
        "three decoders called in turn.",
        "",
        *_paired_rows(policy),
    ]
    print(write("forward-timing.md", lines).read_text())
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
