"""The LKH tuning script runs and compares every setting on the same tours."""

import numpy as np
from tune_lkh import SETTINGS, main, random_tours


def test_tours_are_the_same_for_every_setting():
    """random_tours depends only on (seed, size): every setting is measured on the same input."""
    first, again = random_tours(20, 3, seed=5), random_tours(20, 3, seed=5)
    for (d1, s1), (d2, s2) in zip(first, again, strict=True):
        np.testing.assert_array_equal(d1, d2)
        np.testing.assert_array_equal(s1, s2)
    assert not np.array_equal(random_tours(20, 1, seed=6)[0][1], first[0][1])


def test_table_lists_every_setting_with_the_default_as_reference(capsys):
    """A tiny run prints one row per setting; the default's gap to itself is exactly zero."""
    assert main(["--sizes", "5", "9", "--instances", "2", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    rows = {line.split("  ")[0].strip(): line for line in out.splitlines()[2:-1]}
    assert set(SETTINGS) <= set(rows)
    assert "exact enumeration (<= 6 stops)" in rows
    assert rows["default"].count("+0.000 |") == 2
