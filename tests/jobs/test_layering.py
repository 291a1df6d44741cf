"""The jobs package stays below the HTTP layer: no FastAPI, pydantic or torch."""

from __future__ import annotations

import subprocess
import sys


def test_importing_the_jobs_package_loads_no_web_framework_or_torch():
    """A fresh interpreter that imports service.jobs (store, runner) has not loaded them."""
    code = (
        "import sys, service.jobs, service.jobs.runner, service.jobs.sqlite_store;"
        "print(sorted(m for m in ('fastapi', 'pydantic', 'torch') if m in sys.modules))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
