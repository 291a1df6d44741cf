"""Routing: order each robot's tasks (one TSP per robot).

``LKHSolver`` (the serving solver, the only module that imports elkai), ``TwoOptSolver`` (the
pure-numpy fallback) and ``IsolatedTourSolver`` (either of them in crash-isolated child
processes) all follow the ``TourSolver`` protocol.
"""

from .exact import EXACT_MAX_STOPS, closed_form_order
from .isolated import IsolatedTourSolver
from .lkh import LKHSolver
from .numpy_tsp import TwoOptSolver
from .protocol import TourSolver, route_assignment

__all__ = [
    "EXACT_MAX_STOPS",
    "IsolatedTourSolver",
    "LKHSolver",
    "TourSolver",
    "TwoOptSolver",
    "closed_form_order",
    "route_assignment",
]
