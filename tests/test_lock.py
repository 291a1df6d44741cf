"""The dependency lock (requirements/*.txt): exact pins only, covering pyproject.toml, and the
very versions installed in the environment running the tests."""

from __future__ import annotations

import re
import sys
import tomllib
from importlib.metadata import distributions
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.utils import canonicalize_name

REPO = Path(__file__).resolve().parents[1]
LOCK_DIR = REPO / "requirements"
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
PROJECT = canonicalize_name(PYPROJECT["project"]["name"])
#: A pin as `make lock` writes it: a name, `==`, a release (no local label, marker or hash).
PIN = re.compile(r"^(?P<name>[A-Za-z0-9][A-Za-z0-9._-]*)==(?P<version>[0-9][A-Za-z0-9.]*)$")
REFRESH = "refresh with `make lock`, or reinstall the venv: `make clean && make test`"


def _lines(name: str) -> list[str]:
    text = (LOCK_DIR / name).read_text(encoding="utf-8")
    return [line for line in text.splitlines() if line.strip() and not line.startswith("#")]


def _pins(name: str) -> dict[str, str]:
    """``{canonical name: version}`` of a lock file, following its ``-r`` includes."""
    pins: dict[str, str] = {}
    for line in _lines(name):
        if line.startswith("-r "):
            pins.update(_pins(line[3:].strip()))
            continue
        match = PIN.match(line)
        assert match, f"requirements/{name}: {line!r} is not a pin (name==version)"
        pins[canonicalize_name(match["name"])] = match["version"]
    return pins


RUNTIME, DEV, BUILD = _pins("runtime.txt"), _pins("dev.txt"), _pins("build.txt")


@pytest.mark.parametrize("name", ["runtime.txt", "dev.txt", "build.txt"])
def test_every_line_is_an_exact_pin_once(name):
    """Each line is `name==version` (dev.txt also includes runtime.txt), no name twice, and
    the project itself is never in the lock."""
    names = []
    for line in _lines(name):
        if name == "dev.txt" and line == "-r runtime.txt":
            continue
        match = PIN.match(line)
        assert match, f"requirements/{name}: {line!r} is not a pin (name==version)"
        names.append(canonicalize_name(match["name"]))
    assert len(names) == len(set(names)), f"requirements/{name} names a package twice"
    assert names == sorted(names), f"requirements/{name} is not sorted: {REFRESH}"
    assert PROJECT not in names
    if name == "dev.txt":
        assert _lines(name)[0] == "-r runtime.txt"
        assert not set(names) & set(RUNTIME), "dev.txt repeats a runtime pin"


def _assert_covered(requirements: list[str], pins: dict[str, str], where: str) -> None:
    for text in requirements:
        requirement = Requirement(text)
        name = canonicalize_name(requirement.name)
        assert name in pins, f"{text!r} of pyproject.toml is not in {where}: {REFRESH}"
        assert requirement.specifier.contains(pins[name], prereleases=True), (
            f"{where} pins {name}=={pins[name]}, outside pyproject.toml's {text!r}: {REFRESH}"
        )


def test_the_lock_covers_every_requirement_of_pyproject():
    """Every dependency is pinned in runtime.txt, every extra's in dev.txt (with runtime.txt),
    the build backend in build.txt, each at a version its specifier admits; torch stays at
    exactly 2.13.0."""
    _assert_covered(PYPROJECT["project"]["dependencies"], RUNTIME, "requirements/runtime.txt")
    for extra, requirements in PYPROJECT["project"]["optional-dependencies"].items():
        _assert_covered(requirements, DEV, f"requirements/dev.txt (extra {extra!r})")
    _assert_covered(PYPROJECT["build-system"]["requires"], BUILD, "requirements/build.txt")
    assert RUNTIME["torch"] == "2.13.0"
    assert "pip" in BUILD


def test_the_installed_packages_are_the_locked_ones():
    """The environment running the tests holds every locked package at its locked version and
    nothing the lock does not name (the project itself aside). A local label is allowed:
    `==2.13.0` is what the CPU build `2.13.0+cpu` satisfies (PEP 440)."""
    if sys.prefix == sys.base_prefix:
        pytest.skip("not in a virtual environment: the lock describes the project's venv")
    installed = {canonicalize_name(d.metadata["Name"]): d.version for d in distributions()}
    installed.pop(PROJECT, None)
    locked = DEV | BUILD
    drift = [
        f"{name}: locked {locked.get(name, '(not locked)')}, installed {installed.get(name)}"
        for name in sorted(set(locked) | set(installed))
        if name not in installed
        or name not in locked
        or not SpecifierSet(f"=={locked[name]}").contains(installed[name], prereleases=True)
    ]
    assert not drift, f"the venv is not the lock ({REFRESH}):\n" + "\n".join(drift)
