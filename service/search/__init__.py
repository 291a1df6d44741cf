"""Time-boxed improvement of allocations under the min-max objective (numpy only)."""

from .refiner import LocalSearchRefiner

__all__ = ["LocalSearchRefiner"]
