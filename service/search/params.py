"""The search's parameters: one frozen, self-validating dataclass (every knob of the refiner).

Reachable from a TOML file's ``[search]`` table (``service.solve_params.SolveParams``), hence
from the ``GNPN_SOLVE_PARAMS`` setting and the ``--params`` option of ``gnpn serve`` / ``gnpn
solve``. The defaults are the ones the committed benchmarks were measured with.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

from ..core.errors import InvalidParameterError


@dataclass(frozen=True)
class SearchParams:
    neighbours: int = 10  # granular neighbour list length
    max_starts: int = 4  # starts that get a descent of their own
    start_share: float = 0.25  # time share of phase 1 at most
    min_removed: int = 3  # tasks removed by one ruin: between these ...
    # Ruins of at most 15 tasks (30 % of n below n = 50): larger ones at n >= 100 bought
    # nothing, and the smaller cap at n ~ 50 escapes the basins where the search stalled on
    # mTSPLib (docs/architecture.md, "Ruin size").
    max_removed: int = 15
    removed_fraction: float = 0.3  # ... and at most this fraction of the tasks
    max_string: int = 10  # longest string cut from one route
    blink: float = 0.01  # chance to skip an insertion position
    start_temperature: float = 0.01  # accept up to this relative worsening, cooling to 0
    lkh_share: float = 0.35  # LKH time of phase 2 at most this share of the time spent
    final_share: float = 0.25  # time reserved at most for the final LKH pass
    lexicographic: bool = False  # descent on sorted lengths (pair max first) instead of eq. 10
    safety_s: float = 0.008  # stop this long before the deadline (scheduling jitter)
    # one more start: the giant LKH tour's best split into the robots' tours (search.split),
    # where the time allows it
    split_start: bool = False
    # one more start from n >= BALANCED_MIN_TASKS on a single depot without fleet rules: the
    # balanced sweep (search.starts), where one round of it is predicted to fit in a fifth of
    # the time (never with max_iterations: its rounds are timed)
    balanced_start: bool = False
    # in the descent's step on the longest route, also NCE's exchanges of each of its tasks
    # with its nearest tasks on other routes (not with windows, reassignment costs or loads)
    longest_exchanges: bool = False

    def __post_init__(self) -> None:
        for name in ("neighbours", "max_starts", "min_removed", "max_removed", "max_string"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise InvalidParameterError(f"search.{name} must be an int >= 1, got {value!r}")
        if self.max_removed < self.min_removed:
            raise InvalidParameterError("search.max_removed must be >= search.min_removed")
        for name in ("start_share", "removed_fraction", "lkh_share", "final_share"):
            _check_fraction(name, getattr(self, name), open_low=True)
        _check_fraction("blink", self.blink, open_low=False, open_high=True)
        for name in ("start_temperature", "safety_s"):
            value = getattr(self, name)
            if not _is_real(value) or value < 0 or not math.isfinite(value):
                raise InvalidParameterError(f"search.{name} must be a finite number >= 0")
        for name in ("lexicographic", "split_start", "balanced_start", "longest_exchanges"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidParameterError(f"search.{name} must be true or false")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SearchParams:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InvalidParameterError(f"unknown search parameters {unknown}")
        return cls(**dict(data))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _is_real(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _check_fraction(name: str, value: object, open_low: bool, open_high: bool = False) -> None:
    """``value`` in (0, 1] when ``open_low``, in [0, 1) when ``open_high``."""
    ok = _is_real(value) and math.isfinite(value)  # type: ignore[arg-type]
    if ok:
        number = float(value)  # type: ignore[arg-type]
        ok = (number > 0 if open_low else number >= 0) and (
            number < 1 if open_high else number <= 1
        )
    if not ok:
        interval = "(0, 1]" if open_low else "[0, 1)"
        raise InvalidParameterError(f"search.{name} must be in {interval}, got {value!r}")
