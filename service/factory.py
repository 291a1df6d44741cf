"""Builds the objects of the pipeline from names and paths (used by the CLI, the API and the
benchmarks), so that wiring is written once."""

from __future__ import annotations

import os
from pathlib import Path

from .heuristics.allocators import ALLOCATORS
from .routing.protocol import TourSolver
from .search.parallel import CoreBudget
from .search.params import SearchParams
from .solve_params import SolveParams
from .solver import Allocator, HeuristicAllocator, Refiner, Solver

#: The checkpoint shipped in the repository (trained by ``gnpn train``).
DEFAULT_MODEL_PATH = Path(__file__).resolve().parent.parent / "model_store" / "gnpn"


def build_allocator(name: str = "gnpn", model_path: str | Path | None = None) -> Allocator:
    if name in ALLOCATORS:
        return HeuristicAllocator(name, ALLOCATORS[name])
    if name == "gnpn":
        from .policy.checkpoint import load_policy  # torch only when the policy is wanted

        return load_policy(model_path or DEFAULT_MODEL_PATH)
    raise ValueError(f"unknown allocator {name!r}; choose gnpn or one of {sorted(ALLOCATORS)}")


def build_refiner(
    tour_solver: TourSolver,
    params: SearchParams | None = None,
    search_workers: int = 0,
    worker_tour_solver: TourSolver | None = None,
    cores: CoreBudget | None = None,
) -> Refiner:
    """``search_workers`` > 0: a time-limited request also runs that many helper searches in
    processes of their own while ``cores`` has idle cores (``search.parallel``); each runs
    ``worker_tour_solver`` in-process (default: ``tour_solver``, which must then pickle)."""
    from .search import LocalSearchRefiner

    refiner = LocalSearchRefiner(tour_solver=tour_solver, params=params or SearchParams())
    if search_workers == 0:
        return refiner
    from .search.parallel import ParallelRefiner, SearchWorkers

    workers = SearchWorkers(search_workers, worker_tour_solver or tour_solver, refiner.params)
    return ParallelRefiner(refiner, workers, cores or CoreBudget(available_cores()))


def build_solver(
    allocator: str | Allocator = "gnpn",
    model_path: str | Path | None = None,
    tour_solver: TourSolver | None = None,
    refine: bool = True,
    params: SolveParams | None = None,
    companion: bool = True,
    search_workers: int = 0,
    cores: int | None = None,
    construction: bool = True,
) -> Solver:
    """``params`` set the search and, when no ``tour_solver`` is given, LKH's parameters.
    ``companion``: where the policy was not trained (matrices, other ends, fleet rules) the
    sweep / nearest-depot allocation competes with a learned allocator's (see ``Solver``); a
    non-learned allocator needs no companion. ``search_workers``: helper searches a
    time-limited request may run on idle cores (``search.parallel``; 0: one core per solve),
    of ``cores`` (default: the cores this process may run on). ``construction``: with fleet
    rules the insertion construction competes too (False: the allocator's repaired proposals
    alone)."""
    params = params or SolveParams()
    routing: TourSolver = tour_solver if tour_solver is not None else params.lkh
    if isinstance(allocator, str):
        allocator = build_allocator(allocator, model_path)
    budget = CoreBudget(cores or available_cores())
    refiner = None
    if refine:
        refiner = build_refiner(routing, params.search, search_workers, params.lkh, budget)
    partner = None
    if companion and not isinstance(allocator, HeuristicAllocator):
        partner = HeuristicAllocator("baseline", ALLOCATORS["baseline"])
    return Solver(allocator, routing, refiner, partner, budget, construction)


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity, which containers set)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)
