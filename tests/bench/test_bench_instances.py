"""Tests of the benchmark's instance sets: the paper's protocol, seeds and fleets."""

import numpy as np

from service.bench.instances import PROTOCOL_SIZES, catalogue, select_sets


def test_protocol_sizes_and_default_counts():
    """The paper's eight sizes, 200 instances up to n = 200, 50 at n = 500, 20 at n = 1000."""
    sets = {(s.num_tasks, s.num_robots): s for s in catalogue().values() if s.group == "protocol"}
    assert set(sets) == set(PROTOCOL_SIZES)
    assert sets[(200, 10)].count == 200
    assert sets[(500, 10)].count == 50
    assert sets[(1000, 10)].count == 20
    assert all(s.fleet == "single" and s.layout == "uniform" for s in sets.values())


def test_every_set_has_its_own_seed():
    """No two random sets share a seed, so no instance appears in two columns, except the
    euclid-matrix sets and the window sets: they hold a plain set's very instances (as a matrix,
    with windows) and take its seed; and the capacities of one shipment family and size, which
    share their stops (counted once here)."""
    sets = catalogue()
    seeds = [
        s.seed
        for s in sets.values()
        if s.seed is not None
        and s.layout != "euclid-matrix"
        and s.group not in ("windows", "shipments")
    ]
    shipment_seeds = {
        (s.layout, s.num_tasks, s.num_robots): s.seed
        for s in sets.values()
        if s.group == "shipments"
    }
    seeds += list(shipment_seeds.values())
    assert len(seeds) == len(set(seeds))
    for s in (s for s in sets.values() if s.layout == "euclid-matrix"):
        assert s.seed == sets[s.name.replace("euclid-matrix", "uniform")].seed
    for s in (s for s in sets.values() if s.group == "windows"):
        assert s.seed == sets[s.base].seed


def test_instances_are_reproducible_and_independent_of_the_count():
    """Instance k of a set is the same whatever --instances says."""
    few = select_sets("uniform-50x5", count=2)[0].problems()
    many = select_sets("uniform-50x5", count=5)[0].problems()
    assert len(few) == 2 and len(many) == 5
    np.testing.assert_array_equal(few[1].tasks, many[1].tasks)
    np.testing.assert_array_equal(few[1].depots, many[1].depots)


def test_fleet_variants_place_depots_as_named():
    """multi: a depot per robot; mixed: more than half share one; clustered: a single depot."""
    multi = select_sets("multi-50x5", count=1)[0].problems()[0]
    mixed = select_sets("mixed-100x10", count=1)[0].problems()[0]
    clustered = select_sets("clustered-100x5", count=1)[0].problems()[0]
    assert len(np.unique(multi.depots, axis=0)) == 5
    _, shares = np.unique(mixed.depots, axis=0, return_counts=True)
    assert shares.max() > 10 / 2 and len(shares) > 1
    assert len(np.unique(clustered.depots, axis=0)) == 1


def test_groups_expand_and_mtsplib_has_best_known():
    """--sets mtsplib gives the four maps of Figure 7 with m = 5 first, then m = 2, 3, 7, each
    with its best known value."""
    maps = select_sets("mtsplib", count=7)
    assert [s.name for s in maps[:5]] == [
        "mtsplib-eil51",
        "mtsplib-berlin52",
        "mtsplib-eil76",
        "mtsplib-rat99",
        "mtsplib-eil51-m2",
    ]
    assert len(maps) == 16 and [s.num_robots for s in maps[::4]] == [5, 2, 3, 7]
    assert maps[0].best_known == 118.1338 and maps[0].count == 1
    assert maps[4].best_known == 222.7334 and maps[4].problems()[0].num_robots == 2
    assert maps[3].problems()[0].num_tasks == 98
