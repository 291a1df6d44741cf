"""Segment algebra and schedules: O(1) concatenation equals forward evaluation, and the
schedule keeps every window at the earliest end."""

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from service.core import Problem, Solution
from service.core.constraints import Constraints
from service.core.segments import (
    TIME_TOLERANCE,
    DurationSegment,
    earliest_service_start,
    forward_pass,
    pieces_end_after,
    route_schedule,
    tail_pieces,
)

WINDOW = st.tuples(st.floats(0, 20), st.floats(0, 10)).map(lambda p: (p[0], p[0] + p[1]))


def _stops(draw_windows, services):
    windows = np.full((len(draw_windows), 1, 2), np.inf)
    for i, (a, b) in enumerate(draw_windows):
        windows[i, 0] = (a, b)
    return windows


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(WINDOW, st.floats(0, 3), st.floats(0, 5)), min_size=1, max_size=8),
    st.floats(0, 30),
)
# a start a hair past a zero-width window's end: rounding, not a broken window
@example(stops=[((0.0, 0.0), 0.0, 0.0), ((0.0, 0.0), 0.0, 1e-12)], arrival=0.0)
def test_merged_segment_ends_where_the_forward_pass_does(stops, arrival):
    """One window per stop: the concatenated segment's end after an arrival is the forward
    pass's (inf exactly when the forward pass misses a window)."""
    windows = _stops([w for w, _, _ in stops], None)
    service = np.array([s for _, s, _ in stops])
    legs = np.array([0.0] + [leg for _, _, leg in stops[1:]] + [0.0])
    tasks = np.arange(len(stops))
    segment = DurationSegment.stop(service[0], windows[0, 0, 0], windows[0, 0, 1])
    for k in range(1, len(stops)):
        nxt = DurationSegment.stop(service[k], windows[k, 0, 0], windows[k, 0, 1])
        segment = segment.merge(legs[k], nxt)
    _, _, leave, missed = forward_pass(legs, service, windows, tasks, arrival)
    claimed = float(segment.end_after(arrival))
    if missed:
        assert claimed == np.inf
    else:
        assert abs(claimed - leave) <= 1e-9 * (1 + leave)


def _disjoint(gaps: list[tuple[float, float]]) -> list[list[float]]:
    """Sorted, non-overlapping windows from (gap before, width) pairs."""
    windows, time = [], 0.0
    for gap, width in gaps:
        windows.append([time + gap, time + gap + width])
        time += gap + width + 0.01
    return windows


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.lists(st.tuples(st.floats(0, 6), st.floats(0, 3)), min_size=0, max_size=4),
            st.floats(0, 2),
            st.floats(0, 4),
        ),
        min_size=1,
        max_size=7,
    ),
    st.lists(st.floats(0, 30), min_size=1, max_size=6),
)
def test_tail_pieces_end_where_the_forward_pass_does(stops, arrivals):
    """Several windows per stop: every tail's piecewise end function, reached at any time,
    leaves the last stop when the forward pass from that stop does (inf exactly when the
    forward pass misses a window)."""
    k = len(stops)
    rows = [_disjoint(gaps) if gaps else [[0.0, np.inf]] for gaps, _, _ in stops]
    width = max(len(r) for r in rows)
    windows = np.full((k, width, 2), np.inf)
    for i, row in enumerate(rows):
        windows[i, : len(row)] = row
    service = np.array([s for _, s, _ in stops])
    legs = np.array([0.0] + [leg for _, _, leg in stops[1:]] + [0.0])
    pieces = tail_pieces(windows.tolist(), service.tolist(), legs.tolist(), cap=1000)
    for position, stop in enumerate(pieces):
        assert stop is not None
        count = max(len(stop), 1)
        limit = np.full((len(arrivals), count), -np.inf)
        earliest = np.zeros((len(arrivals), count))
        length = np.zeros((len(arrivals), count))
        for column, (bound, begin, span) in enumerate(stop):
            limit[:, column] = bound + TIME_TOLERANCE * (1.0 + abs(bound))
            earliest[:, column], length[:, column] = begin, span
        claimed = pieces_end_after(limit, earliest, length, np.array(arrivals))
        tasks = np.arange(position, k)
        for arrival, value in zip(arrivals, claimed.tolist()):
            tail_legs = np.concatenate([[arrival], legs[position + 1 :]])
            _, _, leave, missed = forward_pass(tail_legs, service[position:], windows, tasks, 0.0)
            if missed:
                assert value == np.inf
            else:
                assert abs(value - leave) <= 1e-9 * (1 + leave)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.lists(WINDOW, min_size=0, max_size=4).map(sorted),
        min_size=1,
        max_size=6,
    ),
    st.floats(0, 5),
)
def test_schedule_keeps_windows_and_the_earliest_end(rows, earliest_start):
    """Any number of windows: every service starts inside a window after its arrival, no
    departure is earlier than the shift, and no other start time ends earlier."""
    # make windows disjoint and sorted
    clean = []
    for row in rows:
        kept, last = [], -1.0
        for a, b in row:
            if a > last:
                kept.append([a, b])
                last = b
        clean.append(kept)
    k = len(clean)
    rules = Constraints(
        1, k, time_windows=clean, service_time=np.full(k, 0.5), shift=[[earliest_start, np.inf]]
    )
    points = np.column_stack([np.arange(1, k + 1, dtype=float), np.zeros(k)])
    problem = Problem([[0.0, 0.0]], points, constraints=rules)
    solution = Solution.from_lists([list(range(k))])
    schedule = solution.schedules(problem)[0]
    windows = rules.time_windows
    if schedule.missed:
        return
    assert schedule.start_time >= earliest_start
    for position in range(k):
        begin = schedule.service_starts[position]
        assert begin >= schedule.arrivals[position] - 1e-9
        assert earliest_service_start(windows, position, begin) <= begin + 1e-9
    # leaving at the shift's start (the earliest) gives the same end
    legs = np.concatenate([[1.0], np.ones(k - 1), [float(k)]])
    _, _, leave, _ = forward_pass(legs, rules.service_time, windows, np.arange(k), earliest_start)
    assert abs(schedule.end_time - (leave + k)) <= 1e-9 * (1 + leave)
    travel, service = legs.sum(), rules.service_time.sum()
    assert abs(schedule.waiting - (schedule.duration - travel - service)) <= 1e-9 * (1 + leave)


def test_schedule_by_hand():
    """A robot at 0 on a line; task at 1 open [5, 6], task at 2 open [1, 2] or [7, 9]: the
    earliest end is 9.5 (second served at 7), and the latest start that keeps it is 4.5
    (first served at 5.5, the second reached at 7: no waiting at all)."""
    rules = Constraints(
        1, 2, time_windows=[[[5.0, 6.0]], [[1.0, 2.0], [7.0, 9.0]]], service_time=[0.5, 0.5]
    )
    problem = Problem([[0.0, 0.0]], [[1.0, 0.0], [2.0, 0.0]], constraints=rules)
    schedule = Solution.from_lists([[0, 1]]).schedules(problem)[0]
    assert schedule.start_time == 4.5
    assert list(schedule.service_starts) == [5.5, 7.0]
    assert list(schedule.arrivals) == [5.5, 7.0]
    assert schedule.end_time == 9.5
    assert schedule.waiting == 0.0
    assert schedule.feasible


def test_route_schedule_without_windows_is_the_plain_duration():
    """No windows, start 0: the schedule is the route's travel plus service, no waiting."""
    legs = np.array([1.0, 2.0, 3.0])
    windows = np.array([[[0.0, np.inf]], [[0.0, np.inf]]])
    schedule = route_schedule(legs, np.array([0.5, 0.25]), windows, np.arange(2), 0.0, np.inf)
    assert (schedule.start_time, schedule.end_time, schedule.waiting) == (0.0, 6.75, 0.0)
