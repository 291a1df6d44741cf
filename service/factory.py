"""Builds the objects of the pipeline from names and paths (used by the CLI, the API and the
benchmarks), so that wiring is written once."""

from __future__ import annotations

from pathlib import Path

from .heuristics.allocators import ALLOCATORS
from .routing.protocol import TourSolver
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


def build_refiner(tour_solver: TourSolver, params: SearchParams | None = None) -> Refiner:
    from .search import LocalSearchRefiner

    return LocalSearchRefiner(tour_solver=tour_solver, params=params or SearchParams())


def build_solver(
    allocator: str | Allocator = "gnpn",
    model_path: str | Path | None = None,
    tour_solver: TourSolver | None = None,
    refine: bool = True,
    params: SolveParams | None = None,
    companion: bool = True,
) -> Solver:
    """``params`` set the search and, when no ``tour_solver`` is given, LKH's parameters.
    ``companion``: where the policy was not trained (matrices, other ends, fleet rules) the
    sweep / nearest-depot allocation competes with a learned allocator's (see ``Solver``); a
    non-learned allocator needs no companion."""
    params = params or SolveParams()
    routing: TourSolver = tour_solver if tour_solver is not None else params.lkh
    if isinstance(allocator, str):
        allocator = build_allocator(allocator, model_path)
    refiner = build_refiner(routing, params.search) if refine else None
    partner = None
    if companion and not isinstance(allocator, HeuristicAllocator):
        partner = HeuristicAllocator("baseline", ALLOCATORS["baseline"])
    return Solver(allocator, routing, refiner, partner)
