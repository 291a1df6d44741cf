"""Requests with travel-cost matrices: validation with pointers, the core problem, lengths.

A matrix request is all-or-nothing: with ``matrices`` every robot gives ``depot_index`` (or
``start_index``) and every task ``location_index`` (coordinates optional, used by the policy
when all are given); without it, no entity may carry an index. A robot starts at
``start_index`` (default ``depot_index``) and ends at ``end_index`` (default ``depot_index``,
else ``start_index``); an open tour ends at its last task, entered at cost 0
(``TravelCosts.arrivals`` of -1). A ``start`` or ``end`` coordinate needs its index: the
matrix, not the coordinate, says where the robot drives. Entries are checked in numpy (finite,
non-negative, square, both matrices the same size), so millions of them cost milliseconds
and a bad one is reported with its exact pointer.

The objective runs on ``durations`` when given (the makespan is a time), else on
``distances``; route lengths and ``max_distance`` are on ``distances`` when given (with both,
as the problem's second metric, ``Problem.distances``). A durations matrix's entries are times
at speed 1: a robot's ``speed`` divides them like distances.
"""

from __future__ import annotations

import binascii
import math
from dataclasses import dataclass

import numpy as np

from ..core.embedding import classical_mds
from ..core.problem import Problem
from ..core.travel import MAX_COST, TravelCosts
from .errors import ApiError, field_error, invalid_input
from .schemas import AllocateRequest, Matrices, Robot

#: Invalid entries listed at most per matrix (the 422 body stays small).
_MAX_ENTRY_ERRORS = 20


@dataclass(frozen=True)
class MatrixRequest:
    """The validated arrays of a matrix request."""

    costs: np.ndarray  # the objective's matrix (durations if given, else distances)
    distances: np.ndarray | None
    durations: np.ndarray | None
    task_locations: np.ndarray
    start_locations: np.ndarray  # where each robot starts
    end_locations: np.ndarray  # where each robot ends; -1 for an open tour

    @property
    def locations(self) -> np.ndarray:
        """``TravelCosts.locations``: tasks, then each robot's start."""
        return np.concatenate([self.task_locations, self.start_locations])

    @property
    def arrivals(self) -> np.ndarray | None:
        """``TravelCosts.arrivals``: None when every robot ends where it starts."""
        if np.array_equal(self.end_locations, self.start_locations):
            return None
        return np.concatenate([self.task_locations, self.end_locations])

    def travel_costs(self, matrix: np.ndarray) -> TravelCosts:
        return TravelCosts(matrix, self.locations, self.arrivals)


#: The matrices a request may give, each as JSON rows (``name``) or base64 (``name_base64``).
MATRIX_NAMES = ("distances", "durations")


@dataclass(frozen=True)
class DecodedMatrix:
    """One matrix of the request as float64, or the errors that say why it is not one."""

    size: int  # locations: the rows given, or the square root of the entries decoded
    array: np.ndarray | None
    errors: tuple[dict[str, str], ...] = ()


def _base64_size(text: str) -> int:
    """The locations a base64 matrix holds (from its length, without decoding it)."""
    entries = (len(text) // 4 * 3 - text[-2:].count("=")) // 8
    return math.isqrt(max(entries, 0))


def matrix_size(matrices: Matrices, name: str) -> int | None:
    """How many locations the matrix ``name`` covers; None when it is not given."""
    decoded = matrices.decoded.get(name)
    if decoded is not None:
        return int(decoded.size)
    rows = getattr(matrices, name)
    if rows is not None:
        return len(rows)
    text = getattr(matrices, f"{name}_base64")
    return None if text is None else _base64_size(text)


def check_location_limit(matrices: Matrices, max_locations: int) -> None:
    """413 for matrices over more locations than this deployment serves."""
    for name in MATRIX_NAMES:
        size = matrix_size(matrices, name)
        if size is not None and size > max_locations:
            raise ApiError(
                413,
                "too_many_locations",
                f"{name} has {size} locations; this server's limit is {max_locations}",
                limit=max_locations,
            )


def _checked_entries(pointer: str, array: np.ndarray, errors: list[dict[str, str]]) -> bool:
    """Whether every entry is a travel cost; else an error per bad entry (the first few)."""
    bad = ~np.isfinite(array) | (array < 0) | (array > MAX_COST)
    if not bad.any():
        return True
    for row, column in np.argwhere(bad)[:_MAX_ENTRY_ERRORS].tolist():
        value = array[row, column]
        reason = "negative" if value < 0 else "not finite" if not np.isfinite(value) else "huge"
        errors.append(
            field_error(
                f"{pointer}/{row}/{column}",
                f"a travel cost must be finite and in [0, {MAX_COST:g}]: {reason} {float(value)!r}",
                "invalid_cost",
            )
        )
    return False


def _rows_matrix(
    name: str, rows: list[list[float]], errors: list[dict[str, str]]
) -> np.ndarray | None:
    pointer = f"/matrices/{name}"
    size = len(rows)
    if size == 0:  # the schema's minItems already refuses it; kept for a model built in code
        errors.append(field_error(pointer, "a matrix needs at least one location", "too_short"))
        return None
    bad_rows = [i for i, row in enumerate(rows) if len(row) != size]
    if bad_rows:
        for i in bad_rows[:_MAX_ENTRY_ERRORS]:
            errors.append(
                field_error(
                    f"{pointer}/{i}",
                    f"row has {len(rows[i])} entries; a square matrix of {size} rows needs {size}",
                    "not_square",
                )
            )
        return None
    array = np.array(rows, dtype=np.float64)
    return array if _checked_entries(pointer, array, errors) else None


def _base64_matrix(name: str, text: str, errors: list[dict[str, str]]) -> np.ndarray | None:
    """L * L little-endian float64 values, row-major, in standard padded base64: decoded into
    one buffer by numpy, never a Python float per entry. Entry errors point at
    ``/matrices/<name>/<row>/<column>``, the entry's place in the JSON-rows form."""
    pointer = f"/matrices/{name}_base64"
    try:
        raw = binascii.a2b_base64(text, strict_mode=True)
    except (binascii.Error, ValueError) as exc:
        errors.append(
            field_error(
                pointer,
                f"not base64 (RFC 4648 standard alphabet, padded, no whitespace): {exc}",
                "invalid_base64",
            )
        )
        return None
    entries, remainder = divmod(len(raw), 8)
    size = math.isqrt(entries)
    if remainder or size * size != entries or size == 0:
        errors.append(
            field_error(
                pointer,
                f"decodes to {len(raw)} bytes: a matrix of L x L float64 entries needs 8 * L * L "
                f"bytes (L = {size} needs {8 * size * size}, L = {size + 1} needs "
                f"{8 * (size + 1) ** 2})",
                "invalid_matrix_length",
            )
        )
        return None
    # A native-endian copy: the core computes on it, and the decoded bytes are read-only.
    array = np.frombuffer(raw, dtype="<f8").reshape(size, size).astype(np.float64)
    return array if _checked_entries(f"/matrices/{name}", array, errors) else None


def decode_matrices(matrices: Matrices) -> None:
    """Each given matrix as float64 (or its errors) into ``matrices.decoded``, dropping the
    JSON rows and base64 text it came from (a list of Python floats takes about four times the
    array's memory). Idempotent: the parse process of a large body does it before sending the
    request back, and then the arrays travel instead of the lists."""
    for name in MATRIX_NAMES:
        rows = getattr(matrices, name)
        text = getattr(matrices, f"{name}_base64")
        if rows is None and text is None:
            continue
        errors: list[dict[str, str]] = []
        if rows is not None and text is not None:
            errors.append(
                field_error(
                    f"/matrices/{name}_base64",
                    f"give {name} or {name}_base64, not both",
                    "conflicting_fields",
                )
            )
            array, size = None, len(rows)
        elif rows is not None:
            array, size = _rows_matrix(name, rows, errors), len(rows)
        else:
            assert text is not None
            array = _base64_matrix(name, text, errors)
            size = _base64_size(text) if array is None else array.shape[0]
        matrices.decoded[name] = DecodedMatrix(size, array, tuple(errors))
        setattr(matrices, name, None)
        setattr(matrices, f"{name}_base64", None)


def validate_matrix_request(request: AllocateRequest) -> MatrixRequest:
    """The request's matrices and indices, or a 422 listing every problem found."""
    matrices = request.matrices
    assert matrices is not None
    errors: list[dict[str, str]] = []
    if not any(matrices.given(name) for name in MATRIX_NAMES):
        raise invalid_input(
            [
                field_error(
                    "/matrices",
                    "give distances, durations or both (as JSON rows or base64)",
                    "missing",
                )
            ]
        )
    decode_matrices(matrices)
    decoded = [matrices.decoded.get(name) for name in MATRIX_NAMES]
    for matrix in decoded:
        if matrix is not None:
            errors.extend(matrix.errors)
    distances, durations = (None if m is None else m.array for m in decoded)
    sizes = [m.size for m in decoded if m is not None]
    if len(sizes) == 2 and sizes[0] != sizes[1]:
        errors.append(
            field_error(
                "/matrices/durations",
                f"durations cover {sizes[1]} locations, distances {sizes[0]}",
                "size_mismatch",
            )
        )
    size = sizes[0]

    def check_range(pointer: str, value: int | None) -> None:
        if value is not None and size and value >= size:
            errors.append(
                field_error(
                    pointer,
                    f"location {value} is outside the matrices (0..{size - 1})",
                    "out_of_range",
                )
            )

    starts: list[int] = []
    ends: list[int] = []
    for index, robot in enumerate(request.robots):
        pointer = f"/robots/{index}"
        if robot.depot_index is None and robot.start_index is None:
            errors.append(
                field_error(
                    f"{pointer}/depot_index",
                    "with matrices every robot needs depot_index (or start_index)",
                    "missing",
                )
            )
        for field in ("depot_index", "start_index", "end_index"):
            check_range(f"{pointer}/{field}", getattr(robot, field))
        for point, index_field in (("start", "start_index"), ("end", "end_index")):
            if getattr(robot, point) is not None and getattr(robot, index_field) is None:
                errors.append(
                    field_error(
                        f"{pointer}/{index_field}",
                        f"with matrices the robot's {point} is a row of them: give "
                        f"{index_field} ({point} only places it for the policy)",
                        "missing",
                    )
                )
        start = robot.start_index if robot.start_index is not None else robot.depot_index
        start = -1 if start is None else start  # reported above
        end = robot.end_index if robot.end_index is not None else robot.depot_index
        starts.append(start)
        ends.append(-1 if robot.open_tour else start if end is None else end)
    locations = [task.location_index for task in request.tasks]
    for index, value in enumerate(locations):
        if value is None:
            errors.append(
                field_error(
                    f"/tasks/{index}/location_index",
                    "with matrices every task needs location_index",
                    "missing",
                )
            )
        check_range(f"/tasks/{index}/location_index", value)
    if errors:
        raise invalid_input(errors)
    costs = durations if durations is not None else distances
    assert costs is not None
    return MatrixRequest(
        costs=costs,
        distances=distances,
        durations=durations,
        task_locations=np.array(locations, dtype=np.int64),
        start_locations=np.array(starts, dtype=np.int64),
        end_locations=np.array(ends, dtype=np.int64),
    )


def check_no_indices(request: AllocateRequest) -> list[dict[str, str]]:
    """Without matrices an index means nothing, and a coordinate is required (a robot's depot or
    its start)."""
    errors = []
    for kind, index_fields, items in (
        ("robots", ("depot_index", "start_index", "end_index"), request.robots),
        ("tasks", ("location_index",), request.tasks),
    ):
        for index, item in enumerate(items):
            for index_field in index_fields:
                if getattr(item, index_field) is not None:
                    errors.append(
                        field_error(
                            f"/{kind}/{index}/{index_field}",
                            f"{index_field} needs matrices in the request",
                            "index_without_matrices",
                        )
                    )
    for index, robot in enumerate(request.robots):
        if robot.depot is None and robot.start is None:
            errors.append(
                field_error(f"/robots/{index}/depot", "Field required (depot or start)", "missing")
            )
    for index, task in enumerate(request.tasks):
        if task.location is None:
            errors.append(field_error(f"/tasks/{index}/location", "Field required", "missing"))
    return errors


def to_matrix_problem(request: AllocateRequest, parsed: MatrixRequest) -> Problem:
    """The core problem: the objective's matrix, and coordinates for the policy (the request's
    own when every robot's start and every task has them, else an MDS embedding of the
    matrix). Each robot's end is in the costs (``arrivals``): ``Problem.ends`` is not used
    with a matrix and keeps its default."""
    costs = parsed.travel_costs(parsed.costs)
    # With both matrices the objective runs on durations; lengths and max_distance on this.
    distances = None
    if parsed.distances is not None and parsed.durations is not None:
        distances = parsed.travel_costs(parsed.distances)
    open_tour = np.array([robot.open_tour for robot in request.robots], dtype=bool)
    starts = [_policy_start(robot) for robot in request.robots]
    tasks = [task.location for task in request.tasks]
    if all(p is not None for p in starts) and all(p is not None for p in tasks):
        return Problem(starts, tasks, costs, open_tour=open_tour, distances=distances)
    embedded = classical_mds(parsed.distances if parsed.distances is not None else parsed.costs)
    return Problem(
        embedded[parsed.start_locations],
        embedded[parsed.task_locations],
        costs,
        open_tour=open_tour,
        distances=distances,
    )


def _policy_start(robot: Robot) -> list[float] | None:
    """The robot's start as a coordinate, when the request gives it: ``start``, or ``depot``
    where the robot starts at its depot."""
    if robot.start is not None:
        return robot.start
    if robot.start_index is None or robot.start_index == robot.depot_index:
        return robot.depot
    return None
