"""How often the descent applies an exchange between the longest route and another.

    .venv/bin/python benchmarks/tools/exchange_count.py [--sizes 100x5,200x10,500x10]
        [--instances 2] [--seed 0]

For each size, random uniform single-depot instances (``random_problem`` with the seed) from
a random assignment: one full descent (``LocalSearch.descend``, no deadline) with
``exchanges`` on, counting the moves applied by kind (SEGMENT: relocations and strings, SWAP,
TAILS: 2-opt*, EXCHANGE). Then the descent from the same start with exchanges off, for the
final objective of both. Deterministic (no clock in the counts): the same table on every
machine.
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> int:
    from service.core import Objective, Solution, random_problem
    from service.search.local_search import LocalSearch
    from service.search.moves import EXCHANGE, SEGMENT, SWAP, TAILS, Candidates
    from service.search.state import Geometry, SearchState

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100x5,200x10,500x10")
    parser.add_argument("--instances", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    names = {SEGMENT: "segment", SWAP: "swap", TAILS: "2-opt*", EXCHANGE: "exchange"}

    class Counting(LocalSearch):
        def __init__(self, *parts) -> None:
            super().__init__(*parts)
            self.kinds: dict[int, int] = dict.fromkeys(names, 0)

        def apply(self, state, moves: Candidates, index: int, deadline: float) -> None:
            self.kinds[int(moves.kind[index])] += 1
            super().apply(state, moves, index, deadline)

    objective = Objective()
    print("| size | instance | " + " | ".join(names.values()) + " | objective off / on |")
    print("|---|---|" + "---|" * (len(names) + 1))
    for size in args.sizes.split(","):
        n, m = (int(v) for v in size.split("x"))
        rng = np.random.default_rng(args.seed)
        for instance in range(args.instances):
            problem = random_problem(rng, n, m, "single")
            start = Solution.from_assignment_order(rng.integers(0, m, n), m)
            geometry = Geometry(problem)
            values = []
            counts: dict[int, int] = {}
            for exchanges in (False, True):
                state = SearchState(geometry, objective, start)
                search = Counting(geometry, geometry.task_neighbours(10), np.random.default_rng(0))
                search.exchanges = exchanges
                search.descend(state, None, float("inf"))
                values.append(state.value())
                counts = search.kinds
            cells = " | ".join(str(counts[kind]) for kind in names)
            print(f"| {size} | {instance} | {cells} | {values[0]:.4f} / {values[1]:.4f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
