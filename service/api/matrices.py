"""Requests with travel-cost matrices: validation with pointers, the core problem, lengths.

A matrix request is all-or-nothing: with ``matrices`` every robot gives ``depot_index`` and
every task ``location_index`` (coordinates optional, used by the policy when all are given);
without it, no entity may carry an index. Entries are checked in numpy (finite,
non-negative, square, both matrices the same size), so millions of them cost milliseconds
and a bad one is reported with its exact pointer.

The objective runs on ``durations`` when given (the makespan is a time), else on
``distances``; route lengths are reported from ``distances`` when given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.embedding import classical_mds
from ..core.problem import Problem
from ..core.travel import MAX_COST, TravelCosts
from .errors import ApiError, field_error, invalid_input
from .schemas import AllocateRequest, Matrices

#: Invalid entries listed at most per matrix (the 422 body stays small).
_MAX_ENTRY_ERRORS = 20


@dataclass(frozen=True)
class MatrixRequest:
    """The validated arrays of a matrix request."""

    costs: np.ndarray  # the objective's matrix (durations if given, else distances)
    distances: np.ndarray | None
    durations: np.ndarray | None
    task_locations: np.ndarray
    depot_locations: np.ndarray


def check_location_limit(matrices: Matrices, max_locations: int) -> None:
    """413 for matrices over more locations than this deployment serves."""
    for name in ("distances", "durations"):
        rows = getattr(matrices, name)
        if rows is not None and len(rows) > max_locations:
            raise ApiError(
                413,
                "too_many_locations",
                f"{name} has {len(rows)} locations; this server's limit is {max_locations}",
                limit=max_locations,
            )


def _matrix(name: str, rows: list[list[float]], errors: list[dict[str, str]]) -> np.ndarray | None:
    pointer = f"/matrices/{name}"
    size = len(rows)
    if size == 0:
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
    bad = ~np.isfinite(array) | (array < 0) | (array > MAX_COST)
    if bad.any():
        for row, column in np.argwhere(bad)[:_MAX_ENTRY_ERRORS].tolist():
            value = array[row, column]
            reason = "negative" if value < 0 else "not finite" if not np.isfinite(value) else "huge"
            errors.append(
                field_error(
                    f"{pointer}/{row}/{column}",
                    f"a travel cost must be finite and in [0, {MAX_COST:g}]: "
                    f"{reason} {float(value)!r}",
                    "invalid_cost",
                )
            )
        return None
    return array


def validate_matrix_request(request: AllocateRequest) -> MatrixRequest:
    """The request's matrices and indices, or a 422 listing every problem found."""
    matrices = request.matrices
    assert matrices is not None
    errors: list[dict[str, str]] = []
    if matrices.distances is None and matrices.durations is None:
        raise invalid_input(
            [field_error("/matrices", "give distances, durations or both", "missing")]
        )
    distances = durations = None
    if matrices.distances is not None:
        distances = _matrix("distances", matrices.distances, errors)
    if matrices.durations is not None:
        durations = _matrix("durations", matrices.durations, errors)
    sizes = [len(rows) for rows in (matrices.distances, matrices.durations) if rows is not None]
    if len(sizes) == 2 and sizes[0] != sizes[1]:
        errors.append(
            field_error(
                "/matrices/durations",
                f"durations cover {sizes[1]} locations, distances {sizes[0]}",
                "size_mismatch",
            )
        )
    size = sizes[0]
    depots = [robot.depot_index for robot in request.robots]
    locations = [task.location_index for task in request.tasks]
    for kind, field, values in (
        ("robots", "depot_index", depots),
        ("tasks", "location_index", locations),
    ):
        for index, value in enumerate(values):
            if value is None:
                errors.append(
                    field_error(
                        f"/{kind}/{index}/{field}",
                        f"with matrices every {kind[:-1]} needs {field}",
                        "missing",
                    )
                )
            elif size and value >= size:
                errors.append(
                    field_error(
                        f"/{kind}/{index}/{field}",
                        f"location {value} is outside the matrices (0..{size - 1})",
                        "out_of_range",
                    )
                )
    if errors:
        raise invalid_input(errors)
    costs = durations if durations is not None else distances
    assert costs is not None
    return MatrixRequest(
        costs=costs,
        distances=distances,
        durations=durations,
        task_locations=np.array(locations, dtype=np.int64),
        depot_locations=np.array(depots, dtype=np.int64),
    )


def check_no_indices(request: AllocateRequest) -> list[dict[str, str]]:
    """Without matrices an index means nothing, and a coordinate is required."""
    errors = []
    for kind, point, index_field, items in (
        ("robots", "depot", "depot_index", request.robots),
        ("tasks", "location", "location_index", request.tasks),
    ):
        for index, item in enumerate(items):
            if getattr(item, index_field) is not None:
                errors.append(
                    field_error(
                        f"/{kind}/{index}/{index_field}",
                        f"{index_field} needs matrices in the request",
                        "index_without_matrices",
                    )
                )
            if getattr(item, point) is None:
                errors.append(field_error(f"/{kind}/{index}/{point}", "Field required", "missing"))
    return errors


def to_matrix_problem(request: AllocateRequest, parsed: MatrixRequest) -> Problem:
    """The core problem: the objective's matrix, and coordinates for the policy (the request's
    own when every robot and task has them, else an MDS embedding of the matrix)."""
    costs = TravelCosts(
        parsed.costs, np.concatenate([parsed.task_locations, parsed.depot_locations])
    )
    depots = [robot.depot for robot in request.robots]
    tasks = [task.location for task in request.tasks]
    if all(p is not None for p in depots) and all(p is not None for p in tasks):
        return Problem(depots, tasks, costs)
    embedded = classical_mds(parsed.distances if parsed.distances is not None else parsed.costs)
    return Problem(embedded[parsed.depot_locations], embedded[parsed.task_locations], costs)
