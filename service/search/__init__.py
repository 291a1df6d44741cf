"""Time-boxed improvement of allocations under the min-max objective (numpy only)."""

from .params import SearchParams
from .refiner import LocalSearchRefiner
from .result import SearchResult, SearchStats

__all__ = ["LocalSearchRefiner", "SearchParams", "SearchResult", "SearchStats"]
