"""The error taxonomy of the core: every error a caller can cause has a stable machine code."""

from __future__ import annotations


class GnpnError(Exception):
    """Base class of the project's own errors; ``code`` is stable and machine readable."""

    code = "internal_error"


class InvalidProblemError(GnpnError, ValueError):
    """The problem data break a rule (shape, finiteness, counts)."""

    code = "invalid_problem"

    def __init__(self, message: str, *, field: str = "", code: str | None = None) -> None:
        super().__init__(message)
        #: JSON-pointer-like path of the offending field inside the problem, e.g. "/tasks/3".
        self.field = field
        if code is not None:  # a rule with its own stable code (committed work, ...)
            self.code = code


class InvalidSolutionError(GnpnError, ValueError):
    """A solution violates the constraints of the problem (paper eq. 3-8)."""

    code = "invalid_solution"


class InvalidParameterError(GnpnError, ValueError):
    """A parameter object holds a value outside its documented range."""

    code = "invalid_parameter"


class RoutingError(GnpnError, RuntimeError):
    """The tour solver failed (crashed, hung or returned a malformed tour)."""

    code = "routing_failed"


class ModelError(GnpnError, RuntimeError):
    """A checkpoint is missing, malformed or does not match its card."""

    code = "model_unavailable"


class InfeasibleError(GnpnError, ValueError):
    """Not every task can be served and the caller asked for all of them
    (``allow_unassigned: false``); ``unassigned`` holds each left-out task's reason."""

    code = "infeasible"

    def __init__(self, message: str, unassigned: tuple[object, ...]) -> None:
        super().__init__(message)
        #: ``core.feasibility.Unassigned`` entries (typed loosely: errors import nothing).
        self.unassigned = unassigned
