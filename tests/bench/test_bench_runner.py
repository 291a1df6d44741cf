"""Tests of scoring: validation before scoring, recomputed lengths, gaps on the same instances."""

import pytest

from service.bench.instances import select_sets
from service.bench.methods import Method, Run, parse_method
from service.bench.runner import BenchmarkFailure, run_benchmark, summarize
from service.core import Solution


class FixedMethod(Method):
    """A fake row that answers with a given function of the problem."""

    def __init__(self, key, answer, max_instances=None):
        super().__init__(parse_method("sweep"), None, max_instances=max_instances)
        self._key, self.answer = key, answer

    @property
    def key(self):
        return self._key

    def run(self, problem, bench_set):
        solution, reported = self.answer(problem)
        return Run(solution, 0.001, {}, reported)


def one_robot_does_all(problem):
    routes = [list(range(problem.num_tasks))] + [[] for _ in range(problem.num_robots - 1)]
    solution = Solution.from_lists(routes)
    return solution, None


def round_robin(problem):
    routes = [
        list(range(j, problem.num_tasks, problem.num_robots)) for j in range(problem.num_robots)
    ]
    return Solution.from_lists(routes), None


def test_an_invalid_solution_fails_the_run():
    """A solution that drops a task stops the benchmark instead of being scored."""

    def drops_a_task(problem):
        solution, _ = round_robin(problem)
        return Solution(solution.routes[:-1] + (solution.routes[-1][1:],)), None

    sets = select_sets("uniform-50x5", count=2)
    with pytest.raises(BenchmarkFailure, match="invalid solution from drops"):
        run_benchmark(sets, [FixedMethod("drops", drops_a_task)], progress=False)


def test_a_misreported_makespan_fails_the_run():
    """A method whose own makespan disagrees with its routes is not trusted."""

    def lies(problem):
        solution, _ = round_robin(problem)
        return solution, solution.makespan(problem) * 0.5

    sets = select_sets("uniform-50x5", count=1)
    with pytest.raises(BenchmarkFailure, match="reports makespan"):
        run_benchmark(sets, [FixedMethod("liar", lies)], progress=False)


def test_lengths_are_recomputed_and_gaps_use_the_same_instances():
    """Max and total come from the coordinates; a row run on fewer instances is compared on
    those instances only."""
    sets = select_sets("uniform-50x5", count=3)
    methods = [
        FixedMethod("lazy", one_robot_does_all),
        FixedMethod("spread", round_robin),
        FixedMethod("subset", round_robin, max_instances=1),
    ]
    records = run_benchmark(sets, methods, progress=False)
    problems = sets[0].problems()
    lazy = [r for r in records if r.method == "lazy"]
    expected = one_robot_does_all(problems[0])[0].lengths(problems[0])
    assert lazy[0].max_length == pytest.approx(expected.max())
    assert lazy[0].total_length == pytest.approx(expected.sum())
    cells = {c.method: c for c in summarize(sets, methods, records)}
    assert cells["subset"].attempted == 1 and cells["spread"].attempted == 3
    best = [min(r.max_length for r in records if r.instance == k) for k in range(3)]
    mean_lazy = sum(r.max_length for r in lazy) / 3
    assert cells["lazy"].gap == pytest.approx(mean_lazy / (sum(best) / 3) - 1)
    assert cells["spread"].gap == pytest.approx(0.0)
    assert cells["subset"].gap == pytest.approx(0.0)


def test_unsolved_instances_are_counted_not_scored():
    """A method with no solution in time shows 0 solved instead of a made-up length."""
    sets = select_sets("uniform-50x5", count=2)
    records = run_benchmark(sets, [FixedMethod("none", lambda p: (None, None))], progress=False)
    cell = summarize(sets, [FixedMethod("none", None)], records)[0]
    assert (cell.attempted, cell.solved, cell.mean_max_length, cell.gap) == (2, 0, None, None)


def test_every_record_carries_its_bound_and_cells_the_gap_to_it(tmp_path):
    """With a bound cache each answer gets its instance's bound; the cell's gap is mean
    makespan over mean bound on the same instances, and a multi-depot set gets its own bound."""
    from service.bench.bounds import BoundCache

    sets = select_sets("uniform-50x5,multi-50x5", count=2)
    methods = [FixedMethod("spread", round_robin)]
    cache = BoundCache(tmp_path / "bounds.json")
    records = run_benchmark(sets, methods, progress=False, bounds=cache)
    assert (tmp_path / "bounds.json").exists() and cache.computed == 4
    for r in records:
        assert r.lower_bound is not None and 0 < r.lower_bound <= r.makespan
    cells = {c.set: c for c in summarize(sets, methods, records)}
    single = [r for r in records if r.set == "uniform-50x5"]
    mean_bound = sum(r.lower_bound for r in single) / 2
    assert cells["uniform-50x5"].mean_bound == pytest.approx(mean_bound)
    mean_makespan = sum(r.makespan for r in single) / 2
    assert cells["uniform-50x5"].gap_bound == pytest.approx(mean_makespan / mean_bound - 1)


def test_an_answer_below_its_bound_fails_the_run(tmp_path):
    """A bound above a validated answer is a bug in the bound: the run stops."""
    from service.bench.bounds import BoundCache, InstanceBound

    class Inflated(BoundCache):
        def get(self, problem):
            return InstanceBound(1e9, None, None, 1e9, None, None, 0, 0.0)

    sets = select_sets("uniform-50x5", count=1)
    with pytest.raises(BenchmarkFailure, match="below the certified lower bound"):
        run_benchmark(
            sets, [FixedMethod("spread", round_robin)], progress=False, bounds=Inflated(None)
        )
