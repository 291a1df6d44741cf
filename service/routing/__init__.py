"""Routing: order each robot's tasks (one TSP per robot)."""

from .lkh import LKHSolver
from .protocol import TourSolver, closed_form_order, route_assignment

__all__ = ["LKHSolver", "TourSolver", "closed_form_order", "route_assignment"]
