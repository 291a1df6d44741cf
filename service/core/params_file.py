"""Parameter files: TOML read once, every failure an ``InvalidParameterError`` naming the file."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from .errors import InvalidParameterError


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The file's tables; ``what`` names it in the error ("solve parameters", ...)."""
    try:
        with open(path, "rb") as handle:
            return tomllib.load(handle)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise InvalidParameterError(f"cannot read {what} {path}: {exc}") from exc
