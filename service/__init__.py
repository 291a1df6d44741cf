"""gnPN multi-robot task allocation service (min-max multiple TSP)."""

__version__ = "0.1.0"
