"""Graph normalization (paper eq. 12-19): a canonical frame, invariant to how the map lies."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.core import Fleet, Problem, normalize, random_problem
from service.core.normalize import TIE_TOLERANCE, diameter_pair

# Instances are drawn from a seed (not as arbitrary floats), so that exact ties between two
# candidate diameters, which a transform could break either way, have probability zero.
problems = st.builds(
    lambda seed, n, m, fleet: random_problem(np.random.default_rng(seed), n, m, fleet),
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 40),
    m=st.integers(1, 6),
    fleet=st.sampled_from(list(Fleet)),
)
transforms = st.fixed_dictionaries(
    {
        "shift": st.tuples(st.floats(-100, 100), st.floats(-100, 100)),
        "scale": st.floats(0.01, 100),
        "angle": st.floats(0, 2 * math.pi),
    }
)
fast = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@fast
@given(problem=problems, transform=transforms)
def test_features_are_invariant_to_shift_scale_rotation(problem, transform):
    """Random shift, positive scale and rotation leave every feature equal to 1e-9."""
    original = normalize(problem).features
    moved = normalize(problem.transformed(**transform)).features
    np.testing.assert_allclose(moved, original, rtol=0, atol=1e-9)


@fast
@given(problem=problems, transform=transforms, axis=st.sampled_from(["x", "y"]))
def test_features_are_invariant_to_reflection(problem, transform, axis):
    """A mirrored map gets the same features: the frame is chosen with mean y >= 0."""
    flip = np.diag([-1.0, 1.0] if axis == "x" else [1.0, -1.0])
    mirrored = Problem(problem.depots @ flip, problem.tasks @ flip).transformed(**transform)
    np.testing.assert_allclose(
        normalize(mirrored).features, normalize(problem).features, rtol=0, atol=1e-9
    )


@fast
@given(problem=problems)
def test_canonical_frame_puts_the_reference_edge_on_the_unit_x_axis(problem):
    """i* -> (0, 0), j* -> (1, 0), every node within the unit disc, mean y >= 0 (both within the
    tie tolerance)."""
    graph = normalize(problem)
    points = graph.canonical_points
    origin, far = graph.reference_nodes
    np.testing.assert_allclose(points[origin], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(points[far], [1.0, 0.0], atol=1e-12)
    # The reference edge is the diameter, so nothing is farther than 1 from either end.
    assert np.hypot(*points.T).max() <= 1.0 + 1e-12
    assert points[:, 1].mean() >= -TIE_TOLERANCE
    # i* is the denser end of the diameter (eq. 14, our reading): smaller mean distance.
    raw = problem.points
    mean_distance = lambda k: np.hypot(*(raw - raw[k]).T).mean()  # noqa: E731
    diameter = np.hypot(*(raw[far] - raw[origin]))
    assert mean_distance(origin) <= mean_distance(far) + TIE_TOLERANCE * diameter * (1 + 1e-6)
    # to_canonical is the same map as the features.
    np.testing.assert_allclose(graph.to_canonical(raw), points, atol=1e-12)


def test_hand_computed_frame():
    """Tasks (0,0), (4,0), robot (2,1): i* = task 0 (a tie: lower index), depot -> (.5, .25)."""
    graph = normalize(Problem([[2, 1]], [[0, 0], [4, 0]]))
    assert graph.reference_nodes == (0, 1)
    np.testing.assert_allclose(
        graph.features, [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.5, 0.25]], atol=1e-15
    )


def test_denser_end_is_the_origin():
    """Of the diameter's ends, the one nearer to the bulk of the nodes becomes (0, 0)."""
    # Three tasks crowd around x = 10; the diameter runs from (0, 0) to (10, 0).
    problem = Problem([[0, 0]], [[10, 0], [9, 0.5], [9, -0.4], [9.5, 0.1]])
    graph = normalize(problem)
    assert graph.reference_nodes == (0, 4)  # task 0 at (10, 0) is i*, the depot is j*
    np.testing.assert_allclose(graph.canonical_points[4], [1.0, 0.0], atol=1e-15)


def test_robot_tokens():
    """Eq. 18: tasks carry 0, robot j carries (j + 1) / m, even when robots share a depot."""
    problem = Problem([[0.5, 0.5]] * 4, [[0.1, 0.2], [0.9, 0.3]])
    tokens = normalize(problem).features[:, 0]
    np.testing.assert_allclose(tokens, [0, 0, 0.25, 0.5, 0.75, 1.0])


@pytest.mark.parametrize(
    "problem",
    [
        Problem([[0.3, 0.7]], []),  # a single node
        Problem([[5, 5]] * 3, [[5, 5]] * 7),  # all coincident
        Problem([[1e-300, 0]], [[0, 0]]),  # a diameter so short its square underflows
        Problem([[5e-324, 0]], [[0, 0]]),  # a subnormal diameter
    ],
    ids=["single-node", "all-coincident", "tiny-diameter", "subnormal-diameter"],
)
def test_degenerate_inputs_give_finite_features(problem):
    """No reference edge: the features stay finite (every node at the origin)."""
    features = normalize(problem).features
    assert np.isfinite(features).all()
    assert features.shape == (problem.num_tasks + problem.num_robots, 3)


def test_all_coincident_nodes_map_to_the_origin():
    """With no edge to measure by, every node gets canonical (0, 0)."""
    features = normalize(Problem([[5, 5]] * 2, [[5, 5]] * 3)).features
    assert (features[:, 1:] == 0.0).all()


@fast
@given(
    coordinates=st.lists(
        st.tuples(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6)), min_size=1, max_size=12
    ),
    repeat=st.integers(1, 3),
)
def test_arbitrary_and_duplicated_points_give_finite_bounded_features(coordinates, repeat):
    """Any valid input, duplicates included, gives finite features within the unit disc."""
    points = np.repeat(np.array(coordinates, dtype=np.float64), repeat, axis=0)
    features = normalize(Problem(points[:1], points[1:])).features
    assert np.isfinite(features).all()
    assert np.hypot(features[:, 1], features[:, 2]).max() <= 1.0 + 1e-9


def test_features_are_read_only():
    """The normalized graph is immutable like the problem."""
    features = normalize(Problem([[0, 0]], [[1, 1]])).features
    with pytest.raises(ValueError):
        features[0, 0] = 1.0


@fast
@given(problem=problems)
def test_diameter_pair_is_the_farthest_pair(problem):
    """The hull-based diameter equals the brute-force maximum over all pairs."""
    points = problem.points
    i, j, length = diameter_pair(points)
    brute = np.hypot(*(points[:, None] - points[None]).transpose(2, 0, 1)).max()
    assert length == pytest.approx(brute, rel=1e-12)
    assert np.hypot(*(points[i] - points[j])) == pytest.approx(length, rel=1e-12)


def test_hull_with_the_interior_filter_equals_the_plain_monotone_chain():
    """Dropping points deep inside the extreme points' polygon changes no hull: same vertices
    in the same order on uniform, grid (collinear, duplicate), far-off, circular and clustered
    point sets."""
    from service.core.normalize import _monotone_chain, convex_hull_indices

    rng = np.random.default_rng(0)
    for trial in range(500):
        n = int(rng.integers(1, 300))
        kind = trial % 5
        if kind == 0:
            points = rng.random((n, 2))
        elif kind == 1:
            points = np.round(rng.random((n, 2)) * 5) / 5
        elif kind == 2:
            points = rng.normal(size=(n, 2)) * 1e6 + 3e7
        elif kind == 3:
            angle = rng.random(n) * 2 * np.pi
            points = np.stack([np.cos(angle), np.sin(angle)], axis=1)
        else:
            points = np.repeat(rng.random((max(1, n // 10), 2)), 10, axis=0)[:n]
        assert np.array_equal(convex_hull_indices(points), _monotone_chain(points))
