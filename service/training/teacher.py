"""Warm start by imitation: labels from a non-learned allocator in the canonical frame.

Why the canonical frame: with a shared depot the robots are interchangeable, and only their
tokens (eq. 18) tell them apart. Running the sweep on the *normalized* coordinates makes
"sector k goes to robot k" a function of the network's input (the frame fixes where the
sweep starts and its direction), so the labels are learnable. With one depot per robot the
nearest-depot allocator is already a function of the input.
"""

from __future__ import annotations

import numpy as np

from ..baselines.allocators import default_allocation
from ..core.normalize import NormalizedGraph
from ..core.problem import Problem


def canonical_problem(graph: NormalizedGraph) -> Problem:
    points = graph.canonical_points
    return Problem(points[graph.num_tasks :], points[: graph.num_tasks])


def teacher_labels(graph: NormalizedGraph) -> np.ndarray:
    """Robot index per task from the sweep / nearest-depot allocator in the canonical frame."""
    return default_allocation(canonical_problem(graph))
