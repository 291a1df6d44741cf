"""The numpy core: problem, solution, objectives, graph normalization, instances.

Only numpy and the standard library are imported here (a test holds this).
"""

from .errors import (
    GnpnError,
    InvalidParameterError,
    InvalidProblemError,
    InvalidSolutionError,
    ModelError,
    RoutingError,
)
from .generators import Fleet, TaskLayout, instance_set, random_problem
from .normalize import NormalizedGraph, normalize
from .objective import DEFAULT_MAKESPAN_WEIGHT, Objective, makespan, mean_length
from .problem import Problem
from .solution import Solution, tour_length
from .travel import TravelCosts
from .tsplib import MTSPLIB_INSTANCES, load_mtsplib, mtsplib_best_known

__all__ = [
    "DEFAULT_MAKESPAN_WEIGHT",
    "MTSPLIB_INSTANCES",
    "Fleet",
    "GnpnError",
    "InvalidParameterError",
    "InvalidProblemError",
    "InvalidSolutionError",
    "ModelError",
    "NormalizedGraph",
    "Objective",
    "Problem",
    "RoutingError",
    "Solution",
    "TaskLayout",
    "TravelCosts",
    "instance_set",
    "load_mtsplib",
    "makespan",
    "mean_length",
    "mtsplib_best_known",
    "normalize",
    "random_problem",
    "tour_length",
]
