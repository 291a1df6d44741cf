"""Every tunable parameter of a solve, composed per component and loadable from TOML.

    [search]            # service.search.SearchParams: the time-boxed search's knobs
    neighbours = 10
    [lkh]               # service.routing.LKHSolver: LKH's parameters for every tour
    max_trials = 5

Each component validates itself (frozen dataclasses, ``InvalidParameterError`` on a bad or
unknown value), so a file with a typo is refused when it is loaded, not when a request runs
into it. ``GNPN_SOLVE_PARAMS=FILE`` (the service) and ``--params FILE`` (``gnpn serve`` and
``gnpn solve``) load such a file; a missing table keeps that component's defaults.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from .core.errors import InvalidParameterError
from .core.params_file import read_toml
from .routing.lkh import LKHSolver
from .search.params import SearchParams

#: The LKH fields a parameter file may set (``name`` identifies the solver, it is no knob).
_LKH_FIELDS = frozenset(f.name for f in fields(LKHSolver)) - {"name"}


@dataclass(frozen=True)
class SolveParams:
    search: SearchParams = field(default_factory=SearchParams)
    lkh: LKHSolver = field(default_factory=LKHSolver)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SolveParams:
        unknown = sorted(set(data) - {"search", "lkh"})
        if unknown:
            raise InvalidParameterError(f"unknown parameter tables {unknown} (search, lkh)")
        lkh = dict(data.get("lkh", {}))
        unknown = sorted(set(lkh) - _LKH_FIELDS)
        if unknown:
            raise InvalidParameterError(f"unknown lkh parameters {unknown}")
        return cls(search=SearchParams.from_dict(data.get("search", {})), lkh=LKHSolver(**lkh))

    @classmethod
    def from_toml(cls, path: str | Path) -> SolveParams:
        return cls.from_dict(read_toml(path, "solve parameters"))

    def to_dict(self) -> dict[str, Any]:
        lkh = {k: v for k, v in asdict(self.lkh).items() if k in _LKH_FIELDS}
        return {"search": self.search.to_dict(), "lkh": lkh}
