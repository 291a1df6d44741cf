"""Move evaluators: the lengths and objective they predict are the ones apply produces."""

import numpy as np
import pytest

from service.core import Objective, Solution, random_problem
from service.search.local_search import LocalSearch
from service.search.moves import (
    SEGMENT,
    SWAP,
    TAILS,
    anywhere_relocations,
    apply_candidate,
    neighbourhood,
)
from service.search.state import Geometry, SearchState
from service.search.tour import route_length


def random_state(rng, fleet, n=None, m=None):
    n = int(rng.integers(1, 25)) if n is None else n
    m = int(rng.integers(2, 6)) if m is None else m
    problem = random_problem(rng, n, m, fleet)
    solution = Solution.from_assignment_order(rng.integers(0, m, n), m)
    geometry = Geometry(problem)
    return problem, geometry, SearchState(geometry, Objective(0.9), solution)


def check_candidates(state, geometry, moves):
    """Apply every candidate and compare predicted with recomputed lengths and objective."""
    n, m = state.num_tasks, state.num_robots
    for i in range(len(moves)):
        route_a, seq_a, _, route_b, seq_b, _ = apply_candidate(state, moves, i)
        assert (route_a, route_b) == (moves.route_a[i], moves.route_b[i])
        length_a = route_length(geometry, n + route_a, seq_a)
        length_b = route_length(geometry, n + route_b, seq_b)
        assert length_a == pytest.approx(moves.new_a[i], abs=1e-9)
        assert length_b == pytest.approx(moves.new_b[i], abs=1e-9)
        lengths = state.durations.copy()
        lengths[route_a], lengths[route_b] = length_a, length_b
        predicted = state.pair_values(route_a, route_b, moves.new_a[i], moves.new_b[i])
        assert float(predicted) == pytest.approx(state.objective(lengths), abs=1e-9)
        others = [state.sequences[r] for r in range(m) if r not in (route_a, route_b)]
        visited = np.concatenate([seq_a, seq_b, *others]).tolist()
        assert sorted(visited) == list(range(n))


@pytest.mark.parametrize("fleet", ["single", "multi", "mixed"])
def test_granular_moves_predict_exact_lengths_and_objective(fleet):
    """Relocate/string, swap and 2-opt* gains equal the recomputed change, every fleet."""
    rng = np.random.default_rng(11)
    kinds = set()
    for _ in range(6):
        problem, geometry, state = random_state(rng, fleet)
        search = LocalSearch(geometry, geometry.task_neighbours(6), rng)
        sources = np.arange(problem.num_tasks)
        x, y = search.pairs.both(sources)
        moves = neighbourhood(state, x, y, sources, search.empty_routes(state))
        kinds.update(moves.kind.tolist())
        check_candidates(state, geometry, moves)
    assert kinds == {SEGMENT, SWAP, TAILS}


def test_anywhere_relocation_is_the_cheapest_insertion_of_each_route():
    """The long-range relocation finds, per route, the best insertion position (brute force)."""
    rng = np.random.default_rng(5)
    for _ in range(5):
        problem, geometry, state = random_state(rng, "mixed", n=12, m=4)
        moves = anywhere_relocations(state, np.arange(problem.num_tasks))
        check_candidates(state, geometry, moves)
        n = problem.num_tasks
        for i in range(len(moves)):
            robot, task = int(moves.route_b[i]), int(moves.first[i])
            sequence = state.sequences[robot]
            brute = min(
                route_length(geometry, n + robot, np.insert(sequence, k, task))
                for k in range(len(sequence) + 1)
            )
            assert moves.new_b[i] == pytest.approx(brute, abs=1e-9)


def test_empty_routes_are_offered_once_per_depot_location():
    """Moving a task into an empty route costs the round trip, one empty route per depot."""
    rng = np.random.default_rng(2)
    problem = random_problem(rng, 6, 4, "single")
    geometry = Geometry(problem)
    state = SearchState(geometry, Objective(), Solution.from_lists([list(range(6)), [], [], []]))
    search = LocalSearch(geometry, geometry.task_neighbours(3), rng)
    empty = search.empty_routes(state)
    assert len(empty) == 1  # three empty robots share one depot
    x, y = search.pairs.both(np.arange(6))
    moves = neighbourhood(state, x, y, np.arange(6), empty)
    into_empty = moves.take(np.flatnonzero(moves.route_b == empty[0]))
    depot = problem.depots[0]
    expected = 2 * np.hypot(*(problem.tasks[into_empty.first] - depot).T)
    np.testing.assert_allclose(into_empty.new_b, expected, atol=1e-12)


def test_single_route_change_objective_matches_recomputation():
    """values_after (used to place re-inserted tasks) equals the objective recomputed."""
    rng = np.random.default_rng(6)
    _, _, state = random_state(rng, "multi", n=20, m=4)
    new_lengths = rng.random(4) * 3
    for route in range(4):
        lengths = state.durations.copy()
        lengths[route] = new_lengths[route]
        expected = state.objective(lengths)
        assert float(state.values_after(route, new_lengths[route])) == pytest.approx(expected)


@pytest.mark.parametrize("fleet", ["single", "mixed"])
def test_ruin_and_recreate_keep_every_task_exactly_once(fleet):
    """After a ruin and the re-insertion, the state is a valid solution again."""
    rng = np.random.default_rng(13)
    for _ in range(10):
        problem, geometry, state = random_state(rng, fleet, n=30, m=4)
        search = LocalSearch(geometry, geometry.task_neighbours(6), rng)
        removed, touched = search.ruin(state, int(rng.integers(1, 12)), max_string=5)
        assert len(removed) >= 1 and (state.route_of[removed] == -1).all()
        spots = search.recreate(
            state, search.order_for_insertion(state, removed), touched, blink=0.01
        )
        search.polish_touched(state, touched, spots, deadline=float("inf"))
        state.to_solution().validate(problem)
        for robot in range(4):
            depot = problem.num_tasks + robot
            assert state.durations[robot] == pytest.approx(
                route_length(geometry, depot, state.sequences[robot])
            )


@pytest.mark.parametrize("fleet, n", [("single", 60), ("multi", 60), ("single", 1600)])
def test_anywhere_relocations_from_cost_rows_equal_the_pairwise_lookups(fleet, n):
    """The relocations gathered from each source's cost row (full matrix, or on demand above
    its size) are the ones the pairwise lookups give, to the bit."""
    rng = np.random.default_rng(11)
    problem, geometry, state = random_state(rng, fleet, n=n, m=4)
    sources = state.sequences[int(np.argmax(state.durations))]
    assert geometry.rows(sources) is not None
    fast = anywhere_relocations(state, sources)
    geometry.rows = lambda sources: None  # the pairwise path
    slow = anywhere_relocations(state, sources)
    for name in ("kind", "route_a", "route_b", "new_a", "new_b", "first", "last", "anchor"):
        assert np.array_equal(getattr(fast, name), getattr(slow, name)), name


def test_cost_rows_are_refused_where_one_row_cannot_serve_both_directions():
    """Robots that end elsewhere (depot legs differ by direction): no rows, pairwise lookups."""
    from service.core import Problem

    rng = np.random.default_rng(3)
    problem = random_problem(rng, 30, 3)
    other_ends = Problem(problem.depots, problem.tasks, ends=rng.random((3, 2)))
    geometry = Geometry(other_ends)
    assert geometry.free_ends and geometry.rows(np.arange(5)) is None
