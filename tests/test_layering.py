"""The layering holds: the numpy layers never pull in torch or FastAPI."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("torch", "fastapi", "starlette", "pydantic")

NUMPY_LAYERS = [
    "service.core",
    "service.routing",
    "service.routing.isolated",
    "service.routing.numpy_tsp",
    "service.heuristics",
    "service.search",
    "service.solver",
]


def _imported_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr
    return set(done.stdout.split())


@pytest.mark.parametrize("module", NUMPY_LAYERS)
def test_numpy_layers_import_neither_torch_nor_fastapi(module):
    """A fresh interpreter importing this module has no torch, FastAPI or pydantic loaded."""
    assert _imported_after(f"import {module}") == set()


def test_all_numpy_layers_together_and_a_solve():
    """Importing every numpy layer and solving with a baseline still loads nothing heavy."""
    statement = (
        "import service.core, service.routing, service.heuristics, service.search; "
        "from service.solver import Solver, HeuristicAllocator; "
        "from service.heuristics import sweep_allocation; "
        "from service.routing import LKHSolver; "
        "from service.core import load_mtsplib; "
        "Solver(HeuristicAllocator('sweep', sweep_allocation), LKHSolver())"
        ".solve(load_mtsplib('eil51'))"
    )
    assert _imported_after(statement) == set()


def test_the_probe_detects_a_heavy_import():
    """The check itself works: importing the policy does load torch."""
    assert "torch" in _imported_after("import service.policy.policy")
