"""The benchmark's progress bars: tqdm on stderr, behind a small typed interface.

tqdm ships no type stubs (pyproject.toml lets mypy treat it as untyped), so the rest of
``service.bench`` sees the typed ``ProgressBar`` instead, with one set of bar settings.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Protocol

from tqdm import tqdm


class ProgressBar(Protocol):
    def update(self, n: int = 1) -> object: ...

    def set_description(self, desc: str | None = None, refresh: bool = True) -> None: ...


@contextmanager
def progress_bar(total: int, unit: str, enabled: bool = True) -> Iterator[ProgressBar]:
    """A bar of ``total`` ``unit``s on stderr, refreshed at most once a second (a no-op when
    ``enabled`` is false)."""
    with tqdm(
        total=total,
        unit=unit,
        disable=not enabled,
        file=sys.stderr,
        dynamic_ncols=True,
        mininterval=1.0,
    ) as bar:
        yield bar
