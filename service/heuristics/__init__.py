"""Non-learned allocators: the honest reference rows every benchmark shows beside gnPN."""

from .allocators import ALLOCATORS, nearest_depot_allocation, sweep_allocation

__all__ = ["ALLOCATORS", "nearest_depot_allocation", "sweep_allocation"]
