"""From the network's outputs to allocations: greedy argmax or K seeded samples, and the
sector decoder of a network with a sector head."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from ..core.normalize import NormalizedGraph
from ..core.objective import Objective
from ..core.problem import Problem
from ..heuristics.allocators import angular_order, depot_groups, phased_charged_sectors
from ..routing.batched_two_opt import indexed_two_opt_lengths
from .features import canonical_problem
from .fleet import frame_scale
from .robot_matching import FleetEstimates

#: Log-charges are rounded to this grid before cutting, so that tasks a symmetric layout makes
#: equivalent get equal charges although the forward pass rounds them differently (float32).
LOG_CHARGE_RESOLUTION = 1e-3

#: Up to this many tasks, the served greedy decoder of a network with a sector head has two
#: candidates, the sectors and the equity rounds' own allocation, and keeps the one whose
#: 2-opt tours score better (``arbitrated_allocation``). Above it the judge's O(K^3) 2-opt
#: costs too much of the fast path (at (1000, 10) about 40 % of the time LKH takes to route
#: the answer), although the choice would still pay there (docs/training-notes.md).
ARBITER_MAX_TASKS = 300

#: Equity rounds behind the arbiter's second candidate at a single depot (fleets with several
#: depots keep the network's own count, which also decides their lone depots' tasks). On the
#: validation instances one round's allocation served the arbiter as well as two.
ARBITER_ROUNDS = 1

#: Phases of the sector cut among the arbiter's candidates (``charged_sectors``): the cut at
#: phase 0 and at k / P of a sector for k = 1 .. P - 1. The network's charges fix how much each
#: sector holds, not where along the sweep the first cut falls (the canonical frame's angle 0
#: is arbitrary). On the validation instances 8 phases beat the one cut by 1.2-1.5 % with 10
#: robots at n <= 200, and the same 8 phases of the equal-count sweep by 1.2-2.2 %
#: (docs/training-notes.md).
ARBITER_PHASES = 8

#: Above this many tasks the arbiter tries ARBITER_FEW_PHASES phases: the judge's work grows
#: with the square of the tour sizes (8 phases at (300, 10) cost about 30 ms of 2-opt).
ARBITER_MANY_PHASES_MAX_TASKS = 200
ARBITER_FEW_PHASES = 4

#: Canonical coordinates are rounded to this grid before the judge's 2-opt, so that layouts
#: which the frame makes equal up to float rounding get the same tours and the same choice.
ARBITER_GRID = 1e-9

#: The rounds' allocation must score better than the sectors' by this relative margin to be
#: chosen: a tie (up to rounding) keeps the sectors.
ARBITER_MARGIN = 1e-9

#: Spread (standard deviation of the log) of the noise a sample puts on the charges, so that
#: sampled allocations of a shared depot differ in where their sectors are cut.
SAMPLE_CHARGE_NOISE = 0.25


def arbiter_phases(num_tasks: int, most: int = ARBITER_PHASES) -> int:
    """How many phases of the sector cut the arbiter judges for an instance of this size:
    ``most`` up to ARBITER_MANY_PHASES_MAX_TASKS tasks, at most ARBITER_FEW_PHASES above."""
    if most < 1:
        raise ValueError("the arbiter judges at least one phase")
    if num_tasks <= ARBITER_MANY_PHASES_MAX_TASKS:
        return most
    return min(most, ARBITER_FEW_PHASES)


def greedy(log_probs: torch.Tensor) -> torch.Tensor:
    """(T,) the most probable robot of every task (deterministic; ties to the lower index)."""
    return log_probs.argmax(dim=1)


def sample(log_probs: torch.Tensor, count: int, generator: torch.Generator) -> torch.Tensor:
    """(count, T) independent allocations drawn from p(task -> robot), all in one call."""
    if log_probs.shape[0] == 0:
        return torch.zeros((count, 0), dtype=torch.long)
    return torch.multinomial(log_probs.exp(), count, replacement=True, generator=generator).T


def shared_depots(graph: NormalizedGraph) -> list[tuple[np.ndarray, np.ndarray]]:
    """(canonical depot, robots) of every depot that two or more robots share."""
    locations, members = depot_groups(graph.canonical_points[graph.num_tasks :])
    return [(place, robots) for place, robots in zip(locations, members) if len(robots) >= 2]


def sweep_order(graph: NormalizedGraph) -> np.ndarray:
    """The tasks in the sweep's angular order around the (first) depot, canonical frame: the
    order in which ``sector_allocation`` cuts a single depot's tasks."""
    points = graph.canonical_points
    return angular_order(points[graph.num_tasks], points[: graph.num_tasks])


def sector_allocation(
    allocation: np.ndarray, log_charge: np.ndarray, graph: NormalizedGraph, phase: float = 0.0
) -> np.ndarray:
    """``allocation`` with each shared depot's tasks (those it gives to that depot's robots)
    re-cut into angular sectors of equal total charge, one per robot, in the canonical frame
    (so the result keeps the frame's invariance); ``phase`` as in ``charged_sectors``."""
    return phased_sector_allocations(allocation, log_charge, graph, [phase])[0]


def phased_sector_allocations(
    allocation: np.ndarray,
    log_charge: np.ndarray,
    graph: NormalizedGraph,
    phases: Sequence[float],
) -> np.ndarray:
    """(P, T) ``sector_allocation`` at each of the P ``phases`` (every shared depot's cut
    moved by the same phase), sorting each depot's tasks once."""
    base = np.asarray(allocation, dtype=np.int64)
    result = np.tile(base, (len(phases), 1))
    points = graph.canonical_points[: graph.num_tasks]
    grid = LOG_CHARGE_RESOLUTION
    charge = np.exp(np.round(np.asarray(log_charge, dtype=np.float64) / grid) * grid)
    for depot, robots in shared_depots(graph):
        mine = np.flatnonzero(np.isin(base, robots))
        if len(mine) == 0:
            continue
        sectors = phased_charged_sectors(depot, points[mine], len(robots), charge[mine], phases)
        result[:, mine] = robots[sectors]
    return result


def compatible(
    allocation: np.ndarray,
    allowed: np.ndarray | None,
    log_probs: torch.Tensor | np.ndarray,
    graph: NormalizedGraph,
) -> np.ndarray:
    """``allocation`` with every task whose robot lacks a skill it needs (``allowed[i, j]``
    false) given to the most probable allowed robot instead, the nearest (canonical) allowed
    depot where the decoder gives none a finite probability (a start allocation taken with
    certainty). The sector cut chooses robots within a depot by angle alone; this keeps its
    allocations, and every other, within the skills."""
    allocation = np.asarray(allocation, dtype=np.int64)
    if allowed is None or len(allocation) == 0 or allowed.all():
        return allocation
    tasks = np.arange(len(allocation))
    forbidden = ~allowed[tasks, allocation]
    if not forbidden.any():
        return allocation
    values = log_probs.numpy() if isinstance(log_probs, torch.Tensor) else np.asarray(log_probs)
    rows = np.flatnonzero(forbidden)
    robots = allowed.shape[1]
    scores = np.where(allowed[rows], values[rows, :robots], -np.inf)
    points = graph.canonical_points
    distance = np.hypot(*(points[rows, None, :] - points[None, graph.num_tasks :, :]).T).T
    nearest = np.where(allowed[rows], -distance, -np.inf).argmax(axis=1)
    best = np.where(np.isfinite(scores.max(axis=1)), scores.argmax(axis=1), nearest)
    result = allocation.copy()
    result[rows] = best
    return result


def decodes_fleet(problem: Problem) -> bool:
    """The problem is decoded as a fleet (``FleetDecoding``): not the paper's problem (other
    ends or open tours, or any fleet rule), on coordinates, without windows or shifts. The
    paper's problem is decoded as the paper's, as every earlier checkpoint did; so is a
    travel-cost matrix, whose coordinates (given, or embedded from the matrix) are no measure
    of the costs that the estimates behind the matching, the re-cuts and the judge need; and
    so are windows and shifts: the estimates know no waiting, and on every window family the
    fleet decoding served the same plans at 1.3-3.6 times the windowed fast path's time
    (``benchmarks/tools/windows_fast_path.py``, docs/training-notes.md)."""
    rules_or_ends = not problem.constraints.trivial or problem.free_ends
    return rules_or_ends and problem.costs is None and not problem.constraints.timed


def with_service(
    problem: Problem, graph: NormalizedGraph, log_charge: np.ndarray, allocation: np.ndarray
) -> np.ndarray:
    """``log_charge`` (T,) as charges of travel plus service, so that the sector cut balances
    durations where the tasks take time to serve (unchanged without service times).

    The sector head predicts each task's share of a tour's travel, and the cut gives every
    robot of a shared depot the same total charge. A robot's duration is its travel over its
    speed plus its tasks' service times, so the shares are turned into travel lengths (the
    depot's tours as the network cuts them, ``judged_lengths``) and each task's service time
    is added in the same unit (times the depot's mean speed). ``allocation`` gives each task
    its depot (its robot's). Canonical units, so a moved copy is cut the same way."""
    service = problem.constraints.service_time
    if not np.any(service > 0):
        return log_charge
    scale = frame_scale(graph)
    speed = problem.constraints.speed
    travel = judged_lengths([sector_allocation(allocation, log_charge, graph)], graph)[0]
    result = np.asarray(log_charge, dtype=np.float64).copy()
    charge = np.exp(result)
    for _, robots in shared_depots(graph):
        mine = np.flatnonzero(np.isin(allocation, robots))
        if len(mine) == 0:
            continue
        share = charge[mine] / charge[mine].sum()
        time_unit = scale * float(speed[robots].mean())
        mixed = share * float(travel[robots].sum()) + service[mine] * time_unit
        result[mine] = np.log(np.maximum(mixed, np.finfo(np.float64).tiny))
    return result


def fleet_cut(
    allocation: np.ndarray,
    log_charge: np.ndarray,
    graph: NormalizedGraph,
    fleet: FleetEstimates | None,
    steps: FleetDecoding | None = None,
) -> np.ndarray:
    """``sector_allocation`` of a (sampled) allocation, on a ``fleet`` (its estimates, shared
    by an instance's samples) with service times in the charges (``with_service``) and the
    sets handed to the robots they fit (``FleetEstimates.matched``), as ``steps`` say; skills
    are left to ``compatible``."""
    if fleet is None:
        return sector_allocation(allocation, log_charge, graph)
    steps = steps or FleetDecoding()
    if steps.service_charges:
        log_charge = with_service(fleet.problem, graph, log_charge, allocation)
    cut = sector_allocation(allocation, log_charge, graph)
    return fleet.matched(cut) if steps.match_robots else cut


def fleet_estimates(problems: Sequence[Problem]) -> list[FleetEstimates | None]:
    """Per problem the estimates its fleet is decoded with, None where ``decodes_fleet``
    says it is decoded as the paper's problem."""
    return [FleetEstimates(p) if decodes_fleet(p) else None for p in problems]


#: Re-cuts of a fleet's sector cut towards equal estimated durations (``decode_greedy``).
BALANCING_ROUNDS = 2


@dataclass(frozen=True)
class FleetDecoding:
    """What the decoder does on a fleet (``decode_greedy``'s ``fleets``; docs/training.md,
    "Decoding a fleet"); each step can be turned off to measure what it is worth
    (``benchmarks/tools/fleet_decoding_levers.py``)."""

    #: service times in the charges (``with_service``)
    service_charges: bool = True
    #: a shared depot's sets handed to the robots they fit (``FleetEstimates.relabelling``)
    match_robots: bool = True
    #: skilled tasks moved by the mask: the others re-cut around them (``targeted_cut``)
    skill_recut: bool = True
    #: re-cuts towards equal estimated durations (``duration_targets``)
    balancing_rounds: int = BALANCING_ROUNDS
    #: the arbiter ranks estimated durations (``fleet_judge``), not canonical closed tours
    duration_judge: bool = True

    def __post_init__(self) -> None:
        for name in ("service_charges", "match_robots", "skill_recut", "duration_judge"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false")
        rounds = self.balancing_rounds
        if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 0:
            raise ValueError("balancing_rounds must be an integer >= 0")


#: Above ARBITER_MAX_TASKS the served decoder re-cuts the phase-0 cut this many times
#: towards equal estimated durations and keeps the best under the estimates
#: (``decode_greedy``'s ``large_rounds``; docs/training-notes.md, "Large instances").
LARGE_BALANCING_ROUNDS = 3

#: A robot's re-cut sector (``targeted_cut``) holds at least this share of a fair one.
MIN_SECTOR_SHARE = 0.05


def targeted_cut(
    cut: np.ndarray,
    kept: np.ndarray,
    relabel: np.ndarray,
    log_charge: np.ndarray,
    graph: NormalizedGraph,
    phase: float,
    fixed: np.ndarray,
    targets: np.ndarray,
) -> np.ndarray:
    """``kept`` (a sector ``cut`` at ``phase``, handed to robots by ``relabel`` and maybe
    changed since) with every shared depot's tasks that are not ``fixed`` cut again at the
    same phase, in the first cut's angular order and owners (sector k's robot
    ``relabel[robots[k]]``), into sectors whose charge makes up each robot's ``targets``
    (per robot, a total charge) less what its fixed tasks already hold."""
    result = np.asarray(kept, dtype=np.int64).copy()
    points = graph.canonical_points[: graph.num_tasks]
    grid = LOG_CHARGE_RESOLUTION
    charge = np.exp(np.round(np.asarray(log_charge, dtype=np.float64) / grid) * grid)
    for depot, robots in shared_depots(graph):
        mine = np.flatnonzero(np.isin(cut, robots))
        stay = fixed[mine]
        if stay.all():
            continue
        owners = relabel[robots]  # the robot of angular sector k
        position = np.full(graph.num_robots, -1)
        position[owners] = np.arange(len(robots))
        held = np.bincount(position[result[mine[stay]]], charge[mine[stay]], len(robots))
        fair = charge[mine].sum() / len(robots)
        shares = np.maximum(targets[owners] - held, MIN_SECTOR_SHARE * fair)
        order = angular_order(depot, points[mine])
        free = order[np.logical_not(stay)[order]]  # the tasks to cut, in angular order
        cumulated = np.cumsum(charge[mine[free]])
        middle = (cumulated - 0.5 * charge[mine[free]]) / cumulated[-1]
        place = np.mod(middle + phase / len(robots), 1.0)
        bounds = np.cumsum(shares) / shares.sum()
        sector = np.minimum(np.searchsorted(bounds, place, side="right"), len(robots) - 1)
        result[mine[free]] = owners[sector]
    return result


def fair_targets(cut: np.ndarray, log_charge: np.ndarray, graph: NormalizedGraph) -> np.ndarray:
    """(M,) per robot of a shared depot its depot's charge over its robots (0 elsewhere)."""
    grid = LOG_CHARGE_RESOLUTION
    charge = np.exp(np.round(np.asarray(log_charge, dtype=np.float64) / grid) * grid)
    targets = np.zeros(graph.num_robots)
    for _, robots in shared_depots(graph):
        targets[robots] = charge[np.isin(cut, robots)].sum() / len(robots)
    return targets


def duration_targets(
    kept: np.ndarray, log_charge: np.ndarray, durations: np.ndarray, graph: NormalizedGraph
) -> np.ndarray:
    """(M,) per robot of a shared depot the charge it holds in ``kept`` scaled by its depot's
    mean estimated duration over its own (``durations``): where a robot's charge takes longer
    than its depot's mean, it is to hold less, and the depot's total stays."""
    grid = LOG_CHARGE_RESOLUTION
    charge = np.exp(np.round(np.asarray(log_charge, dtype=np.float64) / grid) * grid)
    held = np.bincount(kept, charge, graph.num_robots)
    targets = np.zeros(graph.num_robots)
    for _, robots in shared_depots(graph):
        time = np.maximum(durations[robots], 1e-12)
        scaled = held[robots] * time.mean() / time
        total = held[robots].sum()
        targets[robots] = scaled * total / max(scaled.sum(), 1e-300)
    return targets


def fleet_candidates(
    cuts: Sequence[np.ndarray],
    phases: Sequence[float],
    log_charge: np.ndarray,
    graph: NormalizedGraph,
    estimates: FleetEstimates,
    allowed: np.ndarray | None,
    log_probs: np.ndarray,
    rounds: int = 0,
    match_robots: bool = True,
    skill_recut: bool = True,
) -> list[np.ndarray]:
    """A fleet's candidates from sector ``cuts`` at their ``phases``: each cut handed to the
    robots that fit it (``FleetEstimates.relabelling``) and within the skills, re-cut around
    the skilled tasks where they had to move (``targeted_cut`` to fair shares), then
    ``rounds`` re-cuts towards equal estimated durations (``duration_targets``), each
    handed to robots again; the arbiter judges them all. The cuts go through each step
    together, so that every step's tours are one batched 2-opt. ``match_robots`` false: the
    cut's owners stay; ``skill_recut`` false: the mask's moves stay as they are."""
    estimates.prefetch(cuts)
    robots = np.arange(graph.num_robots)

    def relabelling(allocation: np.ndarray) -> np.ndarray:
        return estimates.relabelling(allocation) if match_robots else robots

    relabels = [relabelling(cut) for cut in cuts]
    fixed_all = np.zeros(graph.num_tasks, dtype=bool)
    if allowed is not None:
        fixed_all = np.asarray(~allowed.all(axis=1), dtype=bool)
    current, fixed = [], []
    for cut, phase, relabel in zip(cuts, phases, relabels):
        matched = relabel[cut]
        kept = compatible(matched, allowed, log_probs, graph)
        pinned = np.zeros(graph.num_tasks, dtype=bool)
        if skill_recut and allowed is not None and not np.array_equal(kept, matched):
            # skilled tasks had to move: they stay, the others make up fair shares
            pinned = fixed_all
            targets = fair_targets(cut, log_charge, graph)
            kept = targeted_cut(cut, kept, relabel, log_charge, graph, phase, pinned, targets)
        current.append(kept)
        fixed.append(pinned)
    found = list(current)
    for _ in range(rounds):
        durations = estimates.durations(current)
        balanced = [
            targeted_cut(
                cut,
                kept,
                relabel,
                log_charge,
                graph,
                phase,
                pinned,
                duration_targets(kept, log_charge, duration, graph),
            )
            for cut, kept, relabel, phase, pinned, duration in zip(
                cuts, current, relabels, phases, fixed, durations
            )
        ]
        # the re-cut moved the sectors' bounds: they may fit other robots now
        estimates.prefetch(balanced)
        again = [relabelling(b) for b in balanced]
        relabels = [a[r] for a, r in zip(again, relabels)]
        current = [compatible(a[b], allowed, log_probs, graph) for a, b in zip(again, balanced)]
        found += current
    return found


def decode_greedy(
    log_probs: torch.Tensor,
    log_charge: torch.Tensor | None,
    graphs: Sequence[NormalizedGraph],
    arbiter: Objective | None = None,
    phases: int = ARBITER_PHASES,
    allowed: Sequence[np.ndarray | None] | None = None,
    fleets: Sequence[FleetEstimates | None] | None = None,
    steps: FleetDecoding | None = None,
    large_rounds: int = 0,
) -> list[np.ndarray]:
    """The deterministic allocation of every instance of a batch: argmax, then (with a sector
    head) charged sectors at each shared depot. With an ``arbiter`` objective (serving), an
    instance of at most ARBITER_MAX_TASKS tasks keeps whichever scores best on that objective
    (``arbitrated_allocation``) of the sector cut at ``arbiter_phases(n, phases)`` phases and
    the plain argmax, the phase-0 cut first (``phases = 1``: the cut and the argmax);
    ``log_probs`` must then be the equity rounds' (the network's ``forward`` with explicit
    ``rounds``). ``allowed``: per instance the skill mask (``fleet.skill_mask``), which every
    allocation returned keeps (``compatible``). ``fleets``: per instance the estimates of
    the fleet to decode (``fleet_estimates``; None: as the paper's problem): service times
    count in the charges (``with_service``), a shared depot's task sets go to the robots they
    fit (``FleetEstimates.matched``), and on coordinates the arbiter ranks by each robot's
    estimated duration (``FleetEstimates.durations``: ends, open tours, speeds, service
    times) instead of canonical closed tours; ``steps`` says
    which of these it does (default: all). ``large_rounds``: above ARBITER_MAX_TASKS, with an
    arbiter, the phase-0 cut and that many re-cuts of it towards equal estimated durations
    compete under the estimates (the fleet's, or the canonical instance's closed tours: one
    cut and its re-cuts cost a fraction of what the judge would cost on every phase)."""
    steps = steps or FleetDecoding()
    choice = greedy(log_probs).numpy()
    values = log_probs.detach().numpy()
    charges = None if log_charge is None else log_charge.detach().numpy()
    result, start = [], 0
    for index, graph in enumerate(graphs):
        block = slice(start, start + graph.num_tasks)
        start += graph.num_tasks
        mask = None if allowed is None else allowed[index]
        estimates = None if fleets is None else fleets[index]
        fleet = None if estimates is None else estimates.problem
        scores = values[block]

        def keep(candidate: np.ndarray) -> np.ndarray:
            if estimates is not None and steps.match_robots:  # noqa: B023
                candidate = estimates.matched(candidate)  # noqa: B023
            return compatible(candidate, mask, scores, graph)  # noqa: B023

        allocation = keep(choice[block])
        if charges is not None:
            charge = charges[block]
            if fleet is not None and steps.service_charges:
                charge = with_service(fleet, graph, charge, allocation)
            if arbiter is not None and graph.num_tasks <= ARBITER_MAX_TASKS:
                count = arbiter_phases(graph.num_tasks, phases)
                shifts = [k / count for k in range(count)]
                phased = phased_sector_allocations(allocation, charge, graph, shifts)
                if estimates is None:
                    cuts = [keep(cut) for cut in phased]
                else:
                    cuts = fleet_candidates(
                        list(phased),
                        shifts,
                        charge,
                        graph,
                        estimates,
                        mask,
                        scores,
                        steps.balancing_rounds,
                        steps.match_robots,
                        steps.skill_recut,
                    )
                judge = None
                if (
                    estimates is not None
                    and steps.duration_judge
                    and estimates.problem.costs is None
                ):
                    judge = fleet_judge(estimates, arbiter)
                allocation = arbitrated_allocation([*cuts, allocation], graph, arbiter, judge)
            elif arbiter is not None and large_rounds > 0:
                cut = sector_allocation(allocation, charge, graph)
                measured = estimates or FleetEstimates(canonical_problem(graph))
                found = fleet_candidates(
                    [cut],
                    [0.0],
                    charge,
                    graph,
                    measured,
                    mask,
                    scores,
                    large_rounds,
                    steps.match_robots and fleet is not None,
                    steps.skill_recut,
                )
                judge = fleet_judge(measured, arbiter)
                allocation = arbitrated_allocation(found, graph, arbiter, judge)
            else:
                allocation = keep(sector_allocation(allocation, charge, graph))
        result.append(allocation)
    return result


def judged_objectives(
    candidates: Sequence[np.ndarray], graph: NormalizedGraph, objective: Objective
) -> np.ndarray:
    """(C,) each candidate allocation's objective over tours that nearest neighbour + 2-opt
    builds in the canonical frame (``routing.batched_two_opt``): a routing-free estimate of
    what LKH will make of it."""
    return objective.batch(judged_lengths(candidates, graph))


def judged_lengths(candidates: Sequence[np.ndarray], graph: NormalizedGraph) -> np.ndarray:
    """(C, M) the canonical length of each candidate's closed tour per robot, nearest
    neighbour + 2-opt. A task set that two robots at one place, or two candidates, share is
    toured once."""
    points = np.round(graph.canonical_points / ARBITER_GRID) * ARBITER_GRID
    tasks, robots = graph.num_tasks, graph.num_robots
    allocations = np.asarray(candidates, dtype=np.int64).reshape(len(candidates), tasks)
    # Robots at one place share one depot node, the first robot standing there: they are
    # interchangeable here, so a sector that two phases give to two of them is one tour.
    _, first, place = np.unique(points[tasks:], axis=0, return_index=True, return_inverse=True)
    depot_node = tasks + first[place.reshape(-1)]
    # Tour (c, r) holds candidate c's tasks for robot r, in index order: one stable sort.
    tour = (np.arange(len(allocations))[:, None] * robots + allocations).reshape(-1)
    order = np.argsort(tour, kind="stable")
    sizes = np.bincount(tour, minlength=len(allocations) * robots)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    nodes = np.repeat(np.tile(depot_node, len(allocations))[:, None], sizes.max() + 1, axis=1)
    sorted_tour = tour[order]
    nodes[sorted_tour, np.arange(len(order)) - starts[sorted_tour] + 1] = order % tasks
    distinct, first_row, slot = np.unique(nodes, axis=0, return_index=True, return_inverse=True)
    lengths = indexed_two_opt_lengths(points, distinct, sizes[first_row])
    slots = slot.reshape(len(allocations), robots)
    return lengths[slots]


def fleet_judge(
    estimates: FleetEstimates, objective: Objective
) -> Callable[[Sequence[np.ndarray]], np.ndarray]:
    """The arbiter's judge on a fleet: ``objective`` over the robots' estimated durations."""

    def judge(candidates: Sequence[np.ndarray]) -> np.ndarray:
        return objective.batch(estimates.durations(candidates))

    return judge


def arbitrated_allocation(
    candidates: Sequence[np.ndarray],
    graph: NormalizedGraph,
    objective: Objective,
    judge: Callable[[Sequence[np.ndarray]], np.ndarray] | None = None,
) -> np.ndarray:
    """The first candidate, unless a later one's judged objective (``judged_objectives``) is
    lower by more than ARBITER_MARGIN: the decoder's deterministic choice among its own
    allocations. LKH still routes the chosen one; the judge only ranks."""
    distinct, seen = [], set()
    for candidate in candidates:
        key = np.asarray(candidate, dtype=np.int64).tobytes()
        if key not in seen:
            seen.add(key)
            distinct.append(candidate)
    if len(distinct) == 1:
        return np.asarray(candidates[0])
    scores = judged_objectives(distinct, graph, objective) if judge is None else judge(distinct)
    best = int(np.argmin(scores))
    if scores[best] < scores[0] * (1.0 - ARBITER_MARGIN):
        return np.asarray(distinct[best])
    return np.asarray(candidates[0])


def noisy_log_charge(
    log_charge: np.ndarray, count: int, rng: np.random.Generator
) -> list[np.ndarray]:
    """``count`` perturbed copies of the log-charges (lognormal noise, SAMPLE_CHARGE_NOISE)."""
    return [
        log_charge + rng.normal(0.0, SAMPLE_CHARGE_NOISE, len(log_charge)) for _ in range(count)
    ]
