"""path_opt: each move's claimed gain is the real change of the path, and results are optima."""

import numpy as np
import pytest

from service.routing import path_opt
from service.routing.numpy_tsp import distance_matrix


def _path_length(block: np.ndarray, order: np.ndarray) -> float:
    return float(block[order[:-1], order[1:]].sum())


@pytest.mark.parametrize("count", [6, 12, 40, 71, 72, 73, 120])
def test_claimed_gain_equals_recomputed_change(count):
    """For random paths on both move finders (table and dense), delta == new - old length."""
    rng = np.random.default_rng(count)
    for _ in range(5):
        nodes = rng.random((count, 2))
        block = distance_matrix(nodes)
        finder = path_opt._best_move_table if count <= path_opt.TABLE_NODES else path_opt._best_move
        move = finder(block, 0.0)
        assert move is not None  # a random order always has an improving move
        order = np.arange(count)
        moved = path_opt._apply(order, move)
        assert moved[0] == 0 and moved[-1] == count - 1  # the ends stay put
        assert sorted(moved.tolist()) == list(range(count))
        change = _path_length(block, moved) - _path_length(block, order)
        assert move[0] == pytest.approx(change, rel=1e-9, abs=1e-12)
        assert change < 0


def test_both_finders_agree_on_the_best_gain():
    """The cached move table and the dense evaluation find the same best delta."""
    rng = np.random.default_rng(5)
    for count in (8, 20, 50, 72):
        block = distance_matrix(rng.random((count, 2)))
        table = path_opt._best_move_table(block, 0.0)
        dense = path_opt._best_move(block, 0.0)
        assert table is not None and dense is not None
        assert table[0] == pytest.approx(dense[0], rel=1e-12)


def test_improve_path_reaches_a_local_optimum_and_shortens():
    """A random path gets strictly shorter, keeps its ends, and no improving move remains."""
    rng = np.random.default_rng(9)
    nodes = rng.random((60, 2))
    path = np.concatenate([[0], rng.permutation(np.arange(1, 59)), [59]])
    block = distance_matrix(nodes[path])
    improved = path_opt.improve_path(path, block)
    assert improved[0] == 0 and improved[-1] == 59
    assert sorted(improved.tolist()) == sorted(path.tolist())
    full = distance_matrix(nodes)
    assert _path_length(full, improved) < 0.6 * _path_length(full, path)
    assert path_opt._best_move(full[np.ix_(improved, improved)], 1e-12) is None


def test_or_opt_reinserts_a_stop_out_of_place():
    """A stop visited out of place on a rectangle is moved back by one or-opt move (-sqrt 2)."""
    # Path along a 2 x 1 rectangle's top, ending at (0, 1); (1, 0) is visited between (1, 1)
    # and (0, 1) instead of between (0, 0) and (2, 0).
    nodes = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
    block = distance_matrix(nodes)
    move = path_opt._best_move(block, 1e-12)
    assert move is not None
    moved = path_opt._apply(np.arange(6), move)
    assert _path_length(block, moved) == pytest.approx(5.0)
    assert moved.tolist() == [0, 4, 1, 2, 3, 5]
