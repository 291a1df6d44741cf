"""The benchmark's instance sets: the paper's protocol (section 5.2), fleet and layout variants,
the mTSPLib maps of Figure 7, instances given as travel-cost matrices (warehouses,
Euclidean matrices; ``matrix_sets``), instances with real fleets' constraints (speeds,
service times, a range limit, open tours, chargers, skills; ``constrained_sets``) and the
same instances with time windows and shifts (``window_sets``), and pickup-and-delivery requests
(``shipment_sets``: built as request bodies, parsed by the API into problems).

Seeds are fixed here and printed with every report, so anyone can regenerate the exact
instances; training must draw from other seeds (it never sees these sets). A set's seed encodes
its family and size (``family * 1_000_000 + n * 100 + m``) so that no two sets share instances.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

from ..core import (
    MTSPLIB_ROBOTS,
    Fleet,
    Problem,
    TaskLayout,
    instance_set,
    load_mtsplib,
    mtsplib_best,
)
from .constrained_sets import (
    CONSTRAINED_KINDS,
    CONSTRAINED_SIZES,
    KIND_WORDS,
    ConstrainedInstance,
    constrained_instances,
)

if TYPE_CHECKING:
    from ..core.warehouse import WarehouseMap
    from .window_sets import WindowedInstance

#: Seed families: a set of family f with n tasks and m robots uses f * 1e6 + 100 n + m.
_FAMILY_SEEDS = {
    ("single", "uniform"): 41,
    ("multi", "uniform"): 42,
    ("mixed", "uniform"): 43,
    ("single", "clustered"): 44,
    # 45: the HTTP driver's requests (service/bench/http_driver.py)
    ("docks", "warehouse"): 46,
    ("docks", "warehouse-oneway"): 47,
    # the constrained sets (service/bench/constrained_sets.py)
    ("single", "speeds"): 48,
    ("single", "service"): 49,
    ("single", "range"): 50,
    ("single", "open"): 51,
    ("single", "start-end"): 52,
    ("single", "skills"): 53,
    # the shipment sets (service/bench/shipment_sets.py): one seed per family and size, the
    # same for every capacity (the same stops)
    ("shipments", "uniform"): 54,
    ("shipments", "clustered"): 55,
    ("shipments", "windows"): 56,
    ("shipments", "warehouse"): 57,
}

#: The matrix sets: warehouses (46 two-way, 47 with one-way aisles) and the Euclidean matrices
#: of the first instances of a uniform set (that set's seed: the very same instances).
MATRIX_SIZES = ((100, 5), (200, 10))
EUCLID_MATRIX_SIZES = ((100, 10),)

#: The paper's sizes (Tables 1-2) that this benchmark runs, with its default instance counts.
PROTOCOL_SIZES = (
    (50, 5),
    (50, 10),
    (100, 5),
    (100, 10),
    (200, 5),
    (200, 10),
    (500, 10),
    (1000, 10),
)

_FLEET_WORDS = {
    "single": "single depot",
    "multi": "one depot per robot",
    "mixed": "mixed fleet",
    "docks": "one dock per robot",
}

_MATRIX_WORDS = {
    "warehouse": "two-way aisles, shortest-path costs on the aisle graph (symmetric), true "
    "node coordinates",
    "warehouse-oneway": "half of the aisles one-way (asymmetric costs), true node coordinates",
    "euclid-matrix": "uniform tasks given only as their Euclidean distance matrix (MDS "
    "coordinates), the same instances as uniform-{n}x{m}",
}


#: The window sets: every family of ``window_sets`` on the instances of these plain sets
#: (instance k of a window set is instance k of its plain set with windows drawn from seed k,
#: as ``benchmarks/tools/windows_bench.py`` draws them).
WINDOW_BASES = ("uniform-100x5", "uniform-200x10", "warehouse-100x5")

_WINDOW_WORDS = {
    "narrow": "one window per task, 10 % of the reference horizon wide",
    "wide": "one window per task, 40 % of the reference horizon wide",
    "shifts": "robot shifts (start in the first 10 % of the horizon, end 10 % after the "
    "reference end) and 40 % windows",
    "mixed": "service times, speeds in [0.7, 1.4], shifts, 10 % windows, half of the tasks "
    "with a second window",
}

#: Instances per shipment set: OR-Tools runs on each of them at T and 10 T (11 s per instance).
SHIPMENT_COUNT = 20
#: The refine budget T of the shipment sets (OR-Tools at T and 10 T).
SHIPMENT_TIME_LIMIT_MS = 1000

_SHIPMENT_WORDS = {
    "uniform": "depot, pickups and drops uniform in the unit square",
    "clustered": "pickups in one cluster, drops in another (Li & Lim style), depot uniform",
    "windows": "the uniform stops with a window on every pickup and drop (40 % of a "
    "feasible reference schedule's horizon wide)",
    "warehouse": "a 10-aisle warehouse (shortest paths along the aisles as the matrix), "
    "robots at the docks, half picks (shelf to dock), half put-aways (dock to shelf)",
}

#: Beyond the paper: more tasks and robots (uniform, single depot; group ``large``).
LARGE_SIZES = ((1000, 20), (2000, 20))


def default_count(num_tasks: int) -> int:
    """200 instances up to n = 200, 50 for n = 500 and 20 beyond (docs/benchmarks.md)."""
    if num_tasks <= 200:
        return 200
    return 50 if num_tasks <= 500 else 20


def default_time_limit_ms(num_tasks: int) -> int:
    """The refine budget T per instance, at which the search's targets are set
    (docs/benchmarks.md)."""
    if num_tasks <= 200:
        return 1000
    if num_tasks <= 500:
        return 5000
    return 10000 if num_tasks <= 1000 else 20000


#: mTSPLib maps are solved with this budget (target: within 3 % of best known in 2 s).
MTSPLIB_TIME_LIMIT_MS = 2000


@dataclass(frozen=True)
class BenchSet:
    """One column of the report: a named, reproducible list of problems."""

    name: str
    #: "protocol", "large", "fleets", "mtsplib", "matrix", "constrained" or "windows": its table
    group: str
    num_tasks: int
    num_robots: int
    fleet: str
    layout: str
    count: int
    seed: int | None  # None for mTSPLib (a fixed map)
    time_limit_ms: int  # the refine budget of this set
    best_known: float | None = None  # mTSPLib only: best known max tour length
    map_name: str = ""  # mTSPLib only: the bundled map
    base: str = ""  # window sets only: the plain set whose instances get the windows
    #: shipment sets only: what a robot carries at once, in totes (None: unlimited)
    capacity: int | None = None

    @property
    def rules_may_leave_tasks(self) -> bool:
        """A set whose rules (limits, skills, windows, shifts) may force tasks out: its answers
        are scored on their makespan with unassigned tasks counted, a broken rule is flagged
        rather than fatal."""
        return self.group in ("constrained", "windows", "shipments")

    def problems(self) -> list[Problem]:
        if self.group == "mtsplib":
            return [load_mtsplib(self.map_name, self.num_robots)]
        if self.seed is None:
            raise ValueError(f"random set {self.name} has no seed")
        if self.group == "constrained":
            return [instance.problem for instance in self.constrained()]
        if self.group == "windows":
            return [instance.problem for instance in self.windowed()]
        if self.group == "shipments":
            from .shipment_sets import shipment_problem

            return [shipment_problem(body) for body in self.shipment_bodies()]
        if self.layout in ("warehouse", "warehouse-oneway"):
            return [problem for problem, _ in self.warehouses()]
        if self.layout == "euclid-matrix":
            from .matrix_sets import euclid_matrix_instances

            return euclid_matrix_instances(self.num_tasks, self.num_robots, self.count, self.seed)
        return instance_set(
            self.num_tasks, self.num_robots, self.count, self.seed, self.fleet, self.layout
        )

    def warehouses(self) -> list[tuple[Problem, WarehouseMap]]:
        """A warehouse set's problems with their maps (for drawing routes on the aisles)."""
        from .matrix_sets import warehouse_instances

        if self.seed is None or not self.layout.startswith("warehouse"):
            raise ValueError(f"{self.name} is not a warehouse set")
        one_way = self.layout == "warehouse-oneway"
        return warehouse_instances(self.num_tasks, self.num_robots, self.count, self.seed, one_way)

    def constrained(self) -> list[ConstrainedInstance]:
        """A constrained set's instances with their reference plans (``range``)."""
        if self.seed is None or self.group != "constrained":
            raise ValueError(f"{self.name} is not a constrained set")
        return constrained_instances(
            self.layout, self.num_tasks, self.num_robots, self.count, self.seed
        )

    def shipment_bodies(self) -> list[dict[str, Any]]:
        """A shipment set's request bodies (``problems()`` parses them through the API)."""
        if self.seed is None or self.group != "shipments":
            raise ValueError(f"{self.name} is not a shipment set")
        return list(
            _shipment_bodies(
                self.layout, self.num_tasks, self.num_robots, self.capacity, self.count, self.seed
            )
        )

    def windowed(self) -> list[WindowedInstance]:
        """A window set's instances with the reference plans their windows were drawn around
        (routed by the service's default LKH, which is deterministic)."""
        if self.group != "windows":
            raise ValueError(f"{self.name} is not a window set")
        from ..factory import build_solver
        from .window_sets import windowed

        plain = with_count(catalogue()[self.base], self.count).problems()
        tour_solver = build_solver("baseline", refine=False).tour_solver
        return [windowed(problem, self.layout, tour_solver, k) for k, problem in enumerate(plain)]

    def describe(self) -> str:
        if self.group == "shipments":
            carried = "unlimited" if self.capacity is None else f"{self.capacity} tote(s)"
            return (
                f"{self.name}: {self.num_tasks} shipments (one tote each), {self.num_robots} "
                f"robots carrying {carried} at once, {_SHIPMENT_WORDS[self.layout]}, "
                f"{self.count} instances, seed {self.seed}"
            )
        if self.group == "windows":
            return (
                f"{self.name}: n={self.num_tasks}, m={self.num_robots}, the instances of "
                f"{self.base} with {_WINDOW_WORDS[self.layout]}, drawn around a feasible "
                f"reference schedule (sweep + LKH; windows seed k for instance k), "
                f"{self.count} instances, seed {self.seed}"
            )
        if self.group == "constrained":
            return (
                f"{self.name}: n={self.num_tasks}, m={self.num_robots}, single depot, uniform "
                f"tasks, {KIND_WORDS[self.layout]}, {self.count} instances, seed {self.seed}"
            )
        if self.group == "matrix":
            words = _MATRIX_WORDS[self.layout].format(n=self.num_tasks, m=self.num_robots)
            return (
                f"{self.name}: n={self.num_tasks}, m={self.num_robots}, {words}, "
                f"{self.count} instances, seed {self.seed}"
            )
        if self.group == "mtsplib":
            return (
                f"{self.name}: n={self.num_tasks}, m={self.num_robots}, "
                f"best known {self.best_known}"
            )
        return (
            f"{self.name}: n={self.num_tasks}, m={self.num_robots}, {_FLEET_WORDS[self.fleet]}, "
            f"{self.layout} tasks, {self.count} instances, seed {self.seed}"
        )


def random_set(
    num_tasks: int,
    num_robots: int,
    fleet: str = "single",
    layout: str = "uniform",
    count: int | None = None,
    group: str = "protocol",
) -> BenchSet:
    fleet, layout = Fleet(fleet).value, TaskLayout(layout).value
    family = _FAMILY_SEEDS[(fleet, layout)]
    prefix = (
        "uniform"
        if (fleet, layout) == ("single", "uniform")
        else ("clustered" if layout == "clustered" else fleet)
    )
    return BenchSet(
        name=f"{prefix}-{num_tasks}x{num_robots}",
        group=group,
        num_tasks=num_tasks,
        num_robots=num_robots,
        fleet=fleet,
        layout=layout,
        count=default_count(num_tasks) if count is None else count,
        seed=family * 1_000_000 + num_tasks * 100 + num_robots,
        time_limit_ms=default_time_limit_ms(num_tasks),
    )


def matrix_set(num_tasks: int, num_robots: int, layout: str, count: int | None = None) -> BenchSet:
    """A set of the matrix group: ``warehouse``, ``warehouse-oneway`` or ``euclid-matrix``."""
    if layout == "euclid-matrix":
        fleet = "single"
        seed = _FAMILY_SEEDS[("single", "uniform")] * 1_000_000  # the uniform set's instances
    else:
        fleet = "docks"
        seed = _FAMILY_SEEDS[(fleet, layout)] * 1_000_000
    return BenchSet(
        name=f"{layout}-{num_tasks}x{num_robots}",
        group="matrix",
        num_tasks=num_tasks,
        num_robots=num_robots,
        fleet=fleet,
        layout=layout,
        count=default_count(num_tasks) if count is None else count,
        seed=seed + num_tasks * 100 + num_robots,
        time_limit_ms=default_time_limit_ms(num_tasks),
    )


def constrained_set(
    num_tasks: int, num_robots: int, kind: str, count: int | None = None
) -> BenchSet:
    """A set of the constrained group (``constrained_sets.CONSTRAINED_KINDS``)."""
    return BenchSet(
        name=f"{kind}-{num_tasks}x{num_robots}",
        group="constrained",
        num_tasks=num_tasks,
        num_robots=num_robots,
        fleet="single",
        layout=kind,
        count=default_count(num_tasks) if count is None else count,
        seed=_FAMILY_SEEDS[("single", kind)] * 1_000_000 + num_tasks * 100 + num_robots,
        time_limit_ms=default_time_limit_ms(num_tasks),
    )


def window_set(base: str, family: str, count: int | None = None) -> BenchSet:
    """``windows-<family>-<base>``: the instances of the plain set ``base`` with the
    ``window_sets`` family's windows (and shifts, service times, speeds)."""
    plain = catalogue_plain()[base]
    return BenchSet(
        name=f"windows-{family}-{base}",
        group="windows",
        num_tasks=plain.num_tasks,
        num_robots=plain.num_robots,
        fleet=plain.fleet,
        layout=family,
        count=default_count(plain.num_tasks) if count is None else count,
        seed=plain.seed,
        time_limit_ms=default_time_limit_ms(plain.num_tasks),
        base=base,
    )


@lru_cache(maxsize=32)
def _shipment_bodies(
    family: str, num_shipments: int, num_robots: int, capacity: int | None, count: int, seed: int
) -> tuple[dict[str, Any], ...]:
    from .shipment_sets import shipment_requests

    return tuple(shipment_requests(family, num_shipments, num_robots, capacity, count, seed))


def shipment_set(
    family: str, num_shipments: int, num_robots: int, capacity: int | None, count: int | None = None
) -> BenchSet:
    """``pd-<family>-<shipments>x<robots>-cap<c>``: a set of the shipments group; its
    ``num_tasks`` counts shipments (each is two stops of the problem)."""
    from .shipment_sets import capacity_name

    return BenchSet(
        name=f"pd-{family}-{num_shipments}x{num_robots}-{capacity_name(capacity)}",
        group="shipments",
        num_tasks=num_shipments,
        num_robots=num_robots,
        fleet="single" if family != "warehouse" else "docks",
        layout=family,
        count=SHIPMENT_COUNT if count is None else count,
        seed=_FAMILY_SEEDS[("shipments", family)] * 1_000_000 + num_shipments * 100 + num_robots,
        time_limit_ms=SHIPMENT_TIME_LIMIT_MS,
        capacity=capacity,
    )


def shipment_catalogue() -> list[BenchSet]:
    """Uniform and clustered at both sizes and every capacity; one window set and one
    warehouse set (``shipment_sets.SINGLE_SET_SIZE`` and ``SINGLE_SET_CAPACITY``)."""
    from .shipment_sets import CAPACITIES, SHIPMENT_SIZES, SINGLE_SET_CAPACITY, SINGLE_SET_SIZE

    sets = [
        shipment_set(family, n, m, capacity)
        for n, m in SHIPMENT_SIZES
        for family in ("uniform", "clustered")
        for capacity in CAPACITIES
    ]
    n, m = SINGLE_SET_SIZE
    sets += [shipment_set(f, n, m, SINGLE_SET_CAPACITY) for f in ("windows", "warehouse")]
    return sets


def mtsplib_set(name: str, num_robots: int = 5) -> BenchSet:
    """``mtsplib-<map>`` for the paper's m = 5, ``mtsplib-<map>-m<m>`` for the others."""
    problem = load_mtsplib(name, num_robots)
    return BenchSet(
        name=f"mtsplib-{name}" if num_robots == 5 else f"mtsplib-{name}-m{num_robots}",
        map_name=name,
        group="mtsplib",
        num_tasks=problem.num_tasks,
        num_robots=num_robots,
        fleet="single",
        layout="mtsplib",
        count=1,
        seed=None,
        time_limit_ms=MTSPLIB_TIME_LIMIT_MS,
        best_known=mtsplib_best(name, num_robots),
    )


def catalogue_plain() -> dict[str, BenchSet]:
    """The sets without windows, by name (the window sets are drawn on some of them)."""
    sets = [random_set(n, m) for n, m in PROTOCOL_SIZES]
    sets += [random_set(n, m, group="large") for n, m in LARGE_SIZES]
    for n, m in ((50, 5), (100, 10)):
        sets.append(random_set(n, m, fleet="multi", group="fleets"))
        sets.append(random_set(n, m, fleet="mixed", group="fleets"))
    sets.append(random_set(100, 5, layout="clustered", group="fleets"))
    sets += [
        mtsplib_set(name, m)
        for m in (5,) + tuple(k for k in MTSPLIB_ROBOTS if k != 5)
        for name in ("eil51", "berlin52", "eil76", "rat99")
    ]
    for layout in ("warehouse", "warehouse-oneway"):
        sets += [matrix_set(n, m, layout) for n, m in MATRIX_SIZES]
    sets += [matrix_set(n, m, "euclid-matrix") for n, m in EUCLID_MATRIX_SIZES]
    sets += [
        constrained_set(n, m, kind) for kind in CONSTRAINED_KINDS for n, m in CONSTRAINED_SIZES
    ]
    return {s.name: s for s in sets}


def catalogue() -> dict[str, BenchSet]:
    """Every set the benchmark knows, by name, at its default instance count."""
    from .window_sets import FAMILIES

    sets = catalogue_plain()
    for base in WINDOW_BASES:
        for family in FAMILIES:
            chosen = window_set(base, family)
            sets[chosen.name] = chosen
    for chosen in shipment_catalogue():
        sets[chosen.name] = chosen
    return sets


#: ``--sets`` accepts these group names as well as set names.
GROUPS = (
    "protocol",
    "large",
    "fleets",
    "mtsplib",
    "matrix",
    "constrained",
    "windows",
    "shipments",
)


def select_sets(spec: str | None, count: int | None = None) -> list[BenchSet]:
    """Sets named in a comma list of set or group names (``None``: all), with ``count`` applied
    to the random sets."""
    known = catalogue()
    if not spec:
        chosen = list(known.values())
    else:
        chosen = []
        for token in (t.strip() for t in spec.split(",") if t.strip()):
            if token in GROUPS:
                chosen += [s for s in known.values() if s.group == token]
            elif token in known:
                chosen.append(known[token])
            else:
                raise ValueError(
                    f"unknown set {token!r}; choose from {', '.join(GROUPS)} or {', '.join(known)}"
                )
    unique = list(dict.fromkeys(chosen))
    if count is not None:
        unique = [with_count(s, count) for s in unique]
    return unique


def with_count(bench_set: BenchSet, count: int) -> BenchSet:
    if bench_set.group == "mtsplib":
        return bench_set
    return BenchSet(**{**bench_set.__dict__, "count": count})
