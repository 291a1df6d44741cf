"""SearchParams: every knob validates itself; unknown names are refused."""

import pytest

from service.core import InvalidParameterError
from service.search import SearchParams


def test_defaults_are_the_benchmarked_ones():
    """The defaults are the values the committed search benchmarks ran with."""
    params = SearchParams()
    assert (params.neighbours, params.max_starts, params.min_removed, params.max_removed) == (
        10,
        4,
        3,
        15,
    )
    assert params.removed_fraction == 0.3
    assert (params.lkh_share, params.final_share, params.safety_s) == (0.35, 0.25, 0.008)


@pytest.mark.parametrize(
    "field, value",
    [
        ("neighbours", 0),
        ("neighbours", 2.5),
        ("max_starts", True),
        ("min_removed", 0),
        ("max_string", -1),
        ("start_share", 0.0),
        ("lkh_share", 1.5),
        ("removed_fraction", float("nan")),
        ("blink", 1.0),
        ("blink", -0.1),
        ("start_temperature", -1.0),
        ("safety_s", float("inf")),
        ("lexicographic", 1),
        ("split_start", "yes"),
    ],
)
def test_out_of_range_values_are_refused(field, value):
    """Each out-of-range or mistyped value raises InvalidParameterError naming the field."""
    with pytest.raises(InvalidParameterError, match=field):
        SearchParams(**{field: value})


def test_removal_bounds_must_be_ordered():
    """max_removed below min_removed is refused."""
    with pytest.raises(InvalidParameterError, match="max_removed"):
        SearchParams(min_removed=10, max_removed=5)


def test_from_dict_round_trip_and_unknown_names():
    """to_dict/from_dict round-trip; an unknown (mistyped) name is refused, not ignored."""
    params = SearchParams(neighbours=6, blink=0.0, lexicographic=True)
    assert SearchParams.from_dict(params.to_dict()) == params
    with pytest.raises(InvalidParameterError, match="neighbors"):
        SearchParams.from_dict({"neighbors": 6})
