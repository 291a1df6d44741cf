"""The one place that evaluates a route: distance and duration segments, and the schedule.

A *segment* summarises a stretch of a route so that two stretches concatenate in O(1)
(PyVRP's ``DistanceSegment`` / ``DurationSegment``; Vidal et al. 2013, "A hybrid genetic
algorithm with adaptive diversity management for a large class of vehicle routing problems
with time-windows"). A duration segment over a stretch holds:

* ``duration``: the least time from the start of the first service to the end of the last
  service, waiting included, time warp excluded;
* ``time_warp``: how much the stretch must travel back in time to keep its windows (0: it
  keeps them);
* ``earliest_start`` / ``latest_start``: the service of the first stop may start in
  ``[earliest_start, latest_start]`` and the stretch then takes ``duration`` with the least
  time warp; starting earlier waits until ``earliest_start``.

``merge`` is the concatenation of Vidal et al. (eq. 4-7), written with numpy so that it
works on floats and on arrays (one entry per candidate move) alike.

**Exactness with several windows.** The O(1) concatenation is exact for one window per stop
(the earliest end of a stretch, as a function of when it is started, is ``max(t, E) + D`` up
to ``L``). With several windows per stop that function has several pieces, and a single
segment cannot hold it. We evaluate such routes *exactly by a forward pass*: a robot that
leaves every stop as early as it can reaches every later stop as early as it can (arrival is
non-decreasing in the departure time and waiting is allowed), so the earliest forward
schedule decides feasibility and the earliest end exactly, whatever the number of windows.
``earliest_service_start`` is that pass's step for one stop (vectorised over stops).

**The schedule of an answer** (``route_schedule``): the robot leaves its start at the latest
time that still gives the earliest possible end (no waiting that a later departure would
avoid), found by a backward pass over the forward schedule; every stop's service starts at
the earliest window time after it arrives. For a request with no windows and no shifts this
is start 0 and no waiting, and the service layer does not even call it (the answer stays bit
for bit as before).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Times are compared with this relative slack (sums of travel in another order differ in the
#: last bits; a plan must not be refused for that).
TIME_TOLERANCE = 1e-9
INFINITY = float("inf")


def late(value: np.ndarray | float, bound: np.ndarray | float) -> np.ndarray:
    """``value > bound`` beyond ``TIME_TOLERANCE`` (relative); an infinite bound never is."""
    return np.asarray(value > bound + TIME_TOLERANCE * (1.0 + np.abs(bound)))


@dataclass(frozen=True)
class DistanceSegment:
    """The travel cost of a stretch (PyVRP's ``DistanceSegment``): concatenation adds the
    edge between the two stretches."""

    distance: np.ndarray | float

    def merge(self, edge: np.ndarray | float, other: DistanceSegment) -> DistanceSegment:
        return DistanceSegment(self.distance + edge + other.distance)


@dataclass(frozen=True)
class DurationSegment:
    """See the module docstring; fields are floats or equally shaped arrays."""

    duration: np.ndarray | float
    time_warp: np.ndarray | float
    earliest_start: np.ndarray | float
    latest_start: np.ndarray | float

    @staticmethod
    def stop(
        service: np.ndarray | float, earliest: np.ndarray | float, latest: np.ndarray | float
    ) -> DurationSegment:
        """One stop whose service (``service`` long) must start in ``[earliest, latest]``."""
        zero = np.zeros_like(np.asarray(service, dtype=np.float64))
        return DurationSegment(service, zero, earliest, latest)

    def merge(self, travel: np.ndarray | float, other: DurationSegment) -> DurationSegment:
        """This stretch, ``travel`` time units of driving, then ``other`` (Vidal et al.)."""
        delta = self.duration - self.time_warp + travel
        wait = np.maximum(other.earliest_start - delta - self.latest_start, 0.0)
        warp = np.maximum(self.earliest_start + delta - other.latest_start, 0.0)
        return DurationSegment(
            self.duration + other.duration + travel + wait,
            self.time_warp + other.time_warp + warp,
            np.maximum(other.earliest_start - delta, self.earliest_start) - wait,
            np.minimum(other.latest_start - delta, self.latest_start) + warp,
        )

    def warped(self) -> np.ndarray:
        """Does the stretch break a window itself? A time warp within the tolerance of its
        latest start is rounding (the forward pass accepts a start a hair past a window's
        end), not a broken window."""
        latest = np.abs(np.asarray(self.latest_start))
        return np.asarray(np.asarray(self.time_warp) > TIME_TOLERANCE * (1.0 + latest))

    def end_after(self, arrival: np.ndarray | float) -> np.ndarray:
        """When the stretch ends if its first stop is reached at ``arrival`` (inf when that is
        past ``latest_start`` or the stretch breaks a window itself)."""
        arrival = np.asarray(arrival, dtype=np.float64)
        end = np.maximum(arrival, self.earliest_start) + self.duration
        broken = late(arrival, self.latest_start) | self.warped()
        return np.asarray(np.where(broken, np.inf, end))


def with_tolerance(bound: np.ndarray) -> np.ndarray:
    """``bound`` plus the slack ``late`` allows (inf stays inf): ``value <= with_tolerance(b)``
    is ``not late(value, b)``, one comparison for callers that check one bound many times."""
    bound = np.asarray(bound, dtype=np.float64)
    return np.asarray(bound + TIME_TOLERANCE * (1.0 + np.abs(bound)))


def earliest_service_start(
    windows: np.ndarray, tasks: np.ndarray | int, arrival: np.ndarray | float
) -> np.ndarray:
    """The earliest time ``>= arrival`` inside one of each task's windows (inf when it
    arrives after the last one). ``windows`` is ``(n, K, 2)``, padded with ``[inf, inf]``
    (always open: one window ``[0, inf]``). A start a hair past a window's end (within
    ``TIME_TOLERANCE``) still counts as inside it."""
    return service_starts(windows[..., 0], with_tolerance(windows[..., 1]), tasks, arrival)


def service_starts(
    opening: np.ndarray, limit: np.ndarray, tasks: np.ndarray | int, arrival: np.ndarray | float
) -> np.ndarray:
    """``earliest_service_start`` from the windows' openings ``(n, K)`` and closings with
    their tolerance (``with_tolerance``), precomputed by callers that time many stops."""
    tasks = np.asarray(tasks)
    arrival = np.asarray(arrival, dtype=np.float64)
    if opening.shape[1] == 1:  # one window per task: no minimum over windows
        start = np.maximum(arrival, opening[tasks, 0])
        return np.asarray(np.where(start <= limit[tasks, 0], start, np.inf))
    start = np.maximum(arrival[..., None], opening[tasks])
    return np.asarray(np.where(start <= limit[tasks], start, np.inf).min(axis=-1))


def window_start(arrival: float, windows: list[list[float]]) -> float:
    """``earliest_service_start`` for one stop in plain floats (the per-stop loops of the
    schedule and of the search): the earliest time ``>= arrival`` inside one of ``windows``
    (sorted, padded with ``[inf, inf]``, as a list), ``INFINITY`` when every one has closed."""
    for earliest, latest in windows:
        if earliest == INFINITY:  # padding: no more windows
            break
        candidate = arrival if arrival > earliest else earliest
        # ``late`` in plain floats (an infinite closing is never late)
        if candidate <= latest + TIME_TOLERANCE * (1.0 + abs(latest)):
            return candidate
    return INFINITY


def latest_starts(
    windows: list[list[list[float]]], service: np.ndarray, legs: np.ndarray, leave: float
) -> np.ndarray:
    """Per stop of a route, the latest service start from which the route can still leave
    its last stop by ``leave`` (-inf where none can): a backward pass in plain floats.
    ``windows`` holds each stop's sorted windows, padded with ``[inf, inf]`` (as a list:
    ``windows[tasks].tolist()``); at each stop the latest time ``<= bound`` inside one of
    its windows, where ``bound`` is the next stop's latest start less the leg between."""
    times = np.asarray(service, dtype=np.float64).tolist()
    leg_list = np.asarray(legs, dtype=np.float64).tolist()
    latest = [0.0] * len(windows)
    bound = float(leave)
    for position in range(len(windows) - 1, -1, -1):
        bound -= times[position]
        best = -INFINITY
        for earliest, closing in windows[position]:
            if not earliest <= bound:  # this window (and every later one) opens too late
                break
            best = closing if closing < bound else bound
        latest[position] = best
        bound = best - leg_list[position]
    return np.array(latest)


@dataclass(frozen=True)
class Schedule:
    """One route's times, all counted from the plan's time 0: ``start_time`` (leaving the
    start), per stop ``arrivals`` and ``service_starts``, ``end_time`` (reaching the end, or
    leaving the last task of an open tour), ``waiting`` (total), and the stops whose window
    was missed (``missed``, positions) and whether the end came after the shift (``overtime``)."""

    start_time: float
    end_time: float
    arrivals: np.ndarray
    service_starts: np.ndarray
    waiting: float
    missed: tuple[int, ...]
    overtime: bool

    @property
    def feasible(self) -> bool:
        return not self.missed and not self.overtime

    @property
    def duration(self) -> float:
        return self.end_time - self.start_time


def forward_pass(
    legs: np.ndarray,
    service: np.ndarray,
    windows: np.ndarray,
    tasks: np.ndarray,
    departure: float,
) -> tuple[np.ndarray, np.ndarray, float, tuple[int, ...]]:
    """``(arrivals, service_starts, leave_last, missed)`` leaving the start at ``departure``;
    ``legs`` holds ``len(tasks) + 1`` travel times (the last one into the end). A missed window
    is recorded and the service starts on arrival, so the rest of the route is still timed.
    (Plain floats in one loop: this runs on every route change of the search.)"""
    rows = windows[np.asarray(tasks, dtype=np.int64)].tolist()
    leg_list = np.asarray(legs, dtype=np.float64).tolist()
    service_list = np.asarray(service, dtype=np.float64).tolist()
    arrivals, starts, time, missed = forward_lists(rows, service_list, leg_list, departure)
    return np.array(arrivals), np.array(starts), time, missed


def forward_lists(
    rows: list[list[list[float]]], service: list[float], legs: list[float], departure: float
) -> tuple[list[float], list[float], float, tuple[int, ...]]:
    """``forward_pass`` on plain lists (``rows``: each stop's padded windows), for callers
    that hold them already (the search times every changed route)."""
    k = len(rows)
    arrivals = [0.0] * k
    starts = [0.0] * k
    missed: list[int] = []
    time = float(departure)
    for position in range(k):
        time += legs[position]
        arrivals[position] = time
        begin = window_start(time, rows[position])
        if begin == INFINITY:
            missed.append(position)
            begin = time
        starts[position] = begin
        time = begin + service[position]
    return arrivals, starts, time, tuple(missed)


def route_schedule(
    legs: np.ndarray,
    service: np.ndarray,
    windows: np.ndarray,
    tasks: np.ndarray,
    earliest_start: float,
    latest_end: float,
) -> Schedule:
    """The schedule described in the module docstring (exact for any number of windows)."""
    tasks = np.asarray(tasks, dtype=np.int64)
    legs = np.asarray(legs, dtype=np.float64)
    service = np.asarray(service, dtype=np.float64)
    arrivals, starts, leave, missed = forward_pass(legs, service, windows, tasks, earliest_start)
    end = leave + float(legs[-1])
    departure = float(earliest_start)
    if not missed and len(tasks):
        # latest service starts that keep this end: backward from the end
        latest = latest_starts(windows[tasks].tolist(), service, legs, end - float(legs[-1]))
        bound = float(latest[0]) - float(legs[0])
        # never earlier than the shift allows (the forward pass left then)
        candidate = max(bound, float(earliest_start))
        # a later start by a rounding error only would shift every time by noise
        if candidate > departure + TIME_TOLERANCE * (1.0 + abs(end)):
            later = forward_pass(legs, service, windows, tasks, candidate)
            if not later[3]:  # (rounding could only ever make it miss by a hair)
                arrivals, starts, leave, missed = later
                departure = candidate
                end = leave + float(legs[-1])
    travel = float(legs.sum())
    waiting = end - departure - travel - float(service.sum())
    if waiting <= TIME_TOLERANCE * (1.0 + abs(end)):  # rounding, not waiting
        waiting = 0.0
    return Schedule(
        start_time=departure,
        end_time=end,
        arrivals=arrivals,
        service_starts=starts,
        waiting=waiting,
        missed=missed,
        overtime=bool(late(end, latest_end)),
    )


@dataclass(frozen=True)
class LoadSegment:
    """What a stretch of a route carries (PyVRP's ``LoadSegment``, extended with shipments);
    fields are arrays whose last axis is the load dimension (any leading axes: one entry per
    stretch or candidate), so two stretches concatenate in O(1) with numpy.

    Started with ``delivery`` on board (the stretch's plain deliveries, loaded at the route's
    start) and nothing else, the stretch holds:

    * ``pickup``: what is on board when it ends: its plain pickups, plus the shipments picked
      up and not dropped in it, less those dropped whose pickup lies before it (so a stretch
      with a drop and without its pickup may end below zero);
    * ``load``: the most on board at any point of it (its start included);
    * ``least``: the least on board at any point (below 0 only when a drop comes before its
      pickup, which the precedence check refuses anyway).

    Concatenation: what ``other`` delivers is on board through all of ``self``, and ``self``
    hands ``pickup`` over to ``other``, so ``load = max(self.load + other.delivery,
    other.load + self.pickup)`` (PyVRP's rule; ``self.pickup`` carries the shipments too).
    A route's load is within capacity iff its segment's ``load <= capacity`` and ``least >=
    0``: the route starts with its deliveries on board and the segment covers every point.
    """

    delivery: np.ndarray
    pickup: np.ndarray
    load: np.ndarray
    least: np.ndarray

    @staticmethod
    def stops(
        delivery: np.ndarray, pickup: np.ndarray, amount: np.ndarray, role: np.ndarray
    ) -> LoadSegment:
        """One segment per stop (rows of ``(k, D)`` arrays; ``role`` 0 task, 1 pickup node, 2
        delivery node): a plain task drops its delivery and loads its pickup, a shipment's
        pickup node loads its amount, its delivery node drops it."""
        delivery = np.asarray(delivery, dtype=np.float64)
        pickup = np.asarray(pickup, dtype=np.float64)
        amount = np.asarray(amount, dtype=np.float64)
        kind = np.asarray(role)[..., None]
        zero = np.zeros_like(amount)
        handed = np.where(kind == 1, amount, np.where(kind == 2, -amount, pickup))
        start = np.where(kind == 0, delivery, zero)
        return LoadSegment(
            delivery=start,
            pickup=handed,
            load=np.maximum(start, handed),
            least=np.minimum(start, handed),
        )

    @staticmethod
    def empty(dims: int) -> LoadSegment:
        """The segment of no stop (a depot): carries nothing."""
        zero = np.zeros(dims, dtype=np.float64)
        return LoadSegment(zero, zero, zero, zero)

    @staticmethod
    def reserved(reserve: np.ndarray) -> LoadSegment:
        """The segment of a robot's start that must leave ``reserve`` free on top of its start
        load (``Constraints.start_reserve``): merged in front of a route, its ``load`` becomes
        ``max(reserve + delivery, load)``, the start's load plus the room it keeps, and every
        later point as before."""
        reserve = np.asarray(reserve, dtype=np.float64)
        zero = np.zeros_like(reserve)
        return LoadSegment(zero, zero, reserve, zero)

    def merge(self, other: LoadSegment) -> LoadSegment:
        """This stretch, then ``other`` (see the class docstring)."""
        return LoadSegment(
            delivery=self.delivery + other.delivery,
            pickup=self.pickup + other.pickup,
            load=np.maximum(self.load + other.delivery, other.load + self.pickup),
            least=np.minimum(self.least + other.delivery, other.least + self.pickup),
        )

    def excess(self, capacity: np.ndarray) -> np.ndarray:
        """How far the most on board exceeds ``capacity``, per dimension (0: within it; an
        infinite capacity is never exceeded)."""
        capacity = np.asarray(capacity, dtype=np.float64)
        over = self.load - capacity
        return np.asarray(np.where(late(self.load, capacity), over, 0.0))

    def fits(self, capacity: np.ndarray) -> np.ndarray:
        """The stretch, started with its deliveries on board, stays in ``[0, capacity]`` in
        every dimension (one bool per leading entry)."""
        within_capacity = ~late(self.load, np.asarray(capacity, dtype=np.float64))
        non_negative = ~late(0.0, self.least)
        return np.asarray((within_capacity & non_negative).all(axis=-1))


def route_load_segment(
    delivery: np.ndarray,
    pickup: np.ndarray,
    amount: np.ndarray,
    role: np.ndarray,
    reserve: np.ndarray | None = None,
) -> LoadSegment:
    """The segment of a whole route from its stops' rows (in route order): the stops merged
    left to right (``LoadSegment.empty`` for a route without stops), behind the start's
    ``LoadSegment.reserved(reserve)`` when the robot keeps room at its start."""
    stops = LoadSegment.stops(delivery, pickup, amount, role)
    dims = np.asarray(amount).shape[-1]
    segment = LoadSegment.empty(dims) if reserve is None else LoadSegment.reserved(reserve)
    for k in range(len(role)):
        segment = segment.merge(
            LoadSegment(stops.delivery[k], stops.pickup[k], stops.load[k], stops.least[k])
        )
    return segment


def load_profile(
    delivery: np.ndarray, pickup: np.ndarray, amount: np.ndarray, role: np.ndarray
) -> np.ndarray:
    """``(k + 1, D)``: what is on board at a route's start and after each of its ``k`` stops
    (rows in route order): the plain deliveries from the start, then ``+= pickup - delivery``
    at a plain task, ``+= amount`` at a pickup node, ``-= amount`` at a delivery node."""
    stops = LoadSegment.stops(delivery, pickup, amount, role)
    start = stops.delivery.sum(axis=0)
    change = stops.pickup - stops.delivery
    return np.asarray(np.vstack([start, start + np.cumsum(change, axis=0)]))


def tail_pieces(
    windows: list[list[list[float]]], service: list[float], legs: list[float], cap: int
) -> list[list[tuple[float, float, float]] | None]:
    """Per stop of a route, when the route leaves its last stop as a function of when it
    reaches that stop, exact for any number of windows per stop: the piecewise
    generalisation of a duration segment (one piece per reachable window combination).

    A stop's function is a list of pieces ``(bound, earliest, length)`` with increasing
    bounds: reaching the stop at ``a <= bound`` of the first piece whose bound is not below
    ``a`` leaves the last stop at ``max(a, earliest) + length``; past the last bound the rest
    of the route breaks a window. (It is non-decreasing: a robot that arrives earlier never
    leaves later, so its domain is one interval and the pieces' bounds order it.) A single
    window per stop gives one piece, Vidal's segment. The pieces of a stop come from those
    of the next one, backwards: for each window ``[E, L]`` of the stop, the next stop is
    reached at ``max(a, E) + service + leg``, which runs over the next stop's pieces in
    order. A stop whose function has more than ``cap`` pieces gets None (as do the stops
    before it): those stretches are timed forward instead.

    ``windows`` holds each stop's sorted windows padded with ``[inf, inf]`` (as a list),
    ``legs[i]`` the travel time from stop ``i - 1`` to stop ``i`` (``legs[0]``, into the
    first stop, is not used). Comparisons keep ``TIME_TOLERANCE`` as ``window_start`` does."""
    k = len(windows)
    pieces: list[list[tuple[float, float, float]] | None] = [None] * k
    if k == 0:
        return pieces
    after = [(latest, earliest, service[k - 1]) for earliest, latest in windows[k - 1]]
    following: list[tuple[float, float, float]] = [p for p in after if p[1] != INFINITY]
    if len(following) > cap:
        return pieces
    pieces[k - 1] = following
    for position in range(k - 2, -1, -1):
        shift = service[position] + legs[position + 1]
        current: list[tuple[float, float, float]] = []
        count = len(following)
        index = 0
        for earliest, latest in windows[position]:
            if earliest == INFINITY:  # padding: no more windows
                break
            reach = earliest + shift  # the earliest the next stop is reached from here
            while index < count:
                bound = following[index][0]
                if reach <= bound + TIME_TOLERANCE * (1.0 + abs(bound)):
                    break
                index += 1
            if index == count:  # the rest breaks a window from here on (and later)
                break
            while index < count:
                bound, next_earliest, length = following[index]
                limit = bound - shift
                begin = next_earliest - shift
                piece = (
                    latest if limit >= latest else limit,
                    begin if begin > earliest else earliest,
                    shift + length,
                )
                current.append(piece)
                if limit >= latest:
                    break
                index += 1
        if len(current) > cap:
            return pieces
        pieces[position] = following = current
    return pieces


def pieces_end_after(
    limit: np.ndarray, earliest: np.ndarray, length: np.ndarray, arrival: np.ndarray
) -> np.ndarray:
    """``tail_pieces`` evaluated for many candidates at once: row ``c`` of the ``(C, P)``
    arrays holds one stretch's pieces (``limit``: each bound with its tolerance added,
    padded with -inf), reached at ``arrival[c]``; the time it leaves its last stop (inf:
    a window broken)."""
    arrival = np.asarray(arrival, dtype=np.float64)
    inside = arrival[:, None] <= limit
    piece = inside.argmax(axis=1)
    rows = np.arange(len(arrival))
    end = np.maximum(arrival, earliest[rows, piece]) + length[rows, piece]
    return np.asarray(np.where(inside[rows, piece], end, np.inf))
