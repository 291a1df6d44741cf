"""Classical multidimensional scaling: planar coordinates for locations known only by costs.

The policy reads coordinates (graph normalization, k-nearest graphs); a request that gives
only a travel-cost matrix still needs them. Classical (Torgerson) MDS of the symmetrised
matrix gives the planar configuration whose Euclidean distances best match it in the
least-squares sense of the double-centred Gram matrix: exact, up to rotation, reflection and
translation, when the costs are Euclidean; on road or aisle networks a faithful enough picture
for allocation, while every length still comes from the matrix itself.
"""

from __future__ import annotations

import numpy as np

from .problem import Problem
from .travel import TravelCosts

#: Up to this many locations a full eigendecomposition (fast enough); above it, a randomised
#: range finder: a full ``eigh`` of a 2,000 x 2,000 matrix costs seconds, the range finder
#: tens of milliseconds (only the top two eigenpairs are wanted).
FULL_EIGEN_LOCATIONS = 300
_OVERSAMPLING = 12
_POWER_ITERATIONS = 3


def _top_eigenpairs(gram: np.ndarray, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``count`` algebraically largest eigenpairs of the symmetric ``gram``."""
    size = gram.shape[0]
    if size <= FULL_EIGEN_LOCATIONS:
        values, vectors = np.linalg.eigh(gram)
    else:
        rng = np.random.default_rng(seed)  # fixed: the same request gets the same embedding
        basis = rng.standard_normal((size, min(size, count + _OVERSAMPLING)))
        for _ in range(_POWER_ITERATIONS):
            basis, _ = np.linalg.qr(gram @ basis)
        small = basis.T @ gram @ basis  # Rayleigh-Ritz on the captured range
        values, rotation = np.linalg.eigh(0.5 * (small + small.T))
        vectors = basis @ rotation
    top = np.argsort(values)[::-1][:count]
    return values[top], vectors[:, top]


def classical_mds(costs: np.ndarray, dimensions: int = 2, seed: int = 0) -> np.ndarray:
    """``(L, dimensions)`` coordinates whose distances approximate the symmetrised ``costs``."""
    matrix = np.asarray(costs, dtype=np.float64)
    count = matrix.shape[0]
    if count == 0:
        return np.zeros((0, dimensions))
    # In place on one working copy: at 2,000 locations every temporary is 32 MB.
    gram = matrix + matrix.T
    gram *= 0.5
    np.square(gram, out=gram)
    # Double centring without forming the centring matrix: B = -1/2 J D^2 J.
    row_mean = gram.mean(axis=1)
    total_mean = float(row_mean.mean())
    gram -= row_mean[:, None]
    gram -= row_mean[None, :]
    gram += total_mean
    gram *= -0.5
    values, vectors = _top_eigenpairs(gram, dimensions, seed)
    scale = np.sqrt(np.clip(values, 0.0, None))
    coordinates = vectors * scale[None, :]
    if coordinates.shape[1] < dimensions:  # fewer locations than dimensions
        padding = np.zeros((count, dimensions - coordinates.shape[1]))
        coordinates = np.concatenate([coordinates, padding], axis=1)
    return np.asarray(coordinates)


def matrix_problem(
    matrix: np.ndarray,
    task_locations: np.ndarray,
    depot_locations: np.ndarray,
    coordinates: np.ndarray | None = None,
) -> Problem:
    """A problem on a travel-cost matrix; ``coordinates[l]`` places location ``l`` for the
    policy, and without them the locations are embedded by classical MDS of the matrix."""
    costs = TravelCosts(matrix, np.concatenate([task_locations, depot_locations]))
    if coordinates is None:
        coordinates = classical_mds(costs.matrix)
    points = np.asarray(coordinates, dtype=np.float64)
    return Problem(points[np.asarray(depot_locations)], points[np.asarray(task_locations)], costs)
