"""Service settings: ``GNPN_*`` environment variables, read by the app factory (never at import).

Limits that depend on the deployment (task and robot counts, body size, time budget, samples)
live here rather than in the request schema; the schema carries bounds that no deployment
would ever lift, and the served /openapi.json states this deployment's caps
(``mapping.spec_with_limits``; the committed openapi/openapi.json states the defaults).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from ..factory import DEFAULT_MODEL_PATH

ENV_PREFIX = "GNPN_"

logger = logging.getLogger("gnpn.api")


def _default_data_dir() -> Path:
    # A user-writable place (the container sets GNPN_DATA_DIR=/var/lib/gnpn, a volume).
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "gnpn"


def _default_solve_concurrency() -> int:
    # One solve per core: the policy runs with ``torch_threads`` threads and LKH is serialized,
    # so more parallel solves than cores only adds context switches.
    return max(1, os.cpu_count() or 1)


class ApiSettings(BaseSettings):
    model_config = SettingsConfigDict(
        env_prefix=ENV_PREFIX, extra="forbid", protected_namespaces=(), frozen=True
    )

    model_path: Path = Field(
        DEFAULT_MODEL_PATH, description="checkpoint directory (card.json + model.safetensors)"
    )
    max_tasks: int = Field(5000, ge=0, description="more tasks in one request: 413")
    max_robots: int = Field(500, ge=1, description="more robots in one request: 413")
    max_body_bytes: int = Field(
        4 * 1024 * 1024, ge=1024, description="larger request bodies: 413, before parsing"
    )
    max_time_limit_ms: int = Field(
        30_000, ge=0, description="cap on options.time_limit_ms; above it: 422 naming the cap"
    )
    max_samples: int = Field(16, ge=0, description="cap on options.samples; above it: 422")
    max_locations: int = Field(
        2000,
        ge=1,
        le=20_000,
        description=(
            "matrices over more locations: 413 (a 2,000-location matrix is ~30 MB of JSON: "
            "raise max_body_bytes with it)"
        ),
    )
    api_key: SecretStr | None = Field(
        None, description="when set, /allocate and /models need 'Authorization: Bearer <key>'"
    )
    torch_threads: int = Field(1, ge=1, le=256, description="intra-op threads of the policy")
    policy_arbiter: bool = Field(
        True,
        description=(
            "the greedy decoder chooses among the sector cut at several phases and one equity"
            " round's allocation by a 2-opt judge (up to 300 tasks): 1-5 % shorter plans for"
            " 3-20 ms more of the fast path; false serves the sector cut alone"
        ),
    )
    policy_arbiter_phases: int = Field(
        8,
        ge=1,
        le=32,
        description=(
            "phases of the sector cut the arbiter judges up to 200 tasks (at most 4 above):"
            " 1 judges the cut and the rounds' allocation only, the cheapest arbiter"
        ),
    )
    companion: bool = Field(
        True,
        description=(
            "on matrices, other ends and fleet rules the sweep / nearest-depot allocation and"
            " the insertion construction compete with the policy's proposal; false serves the"
            " policy's proposal alone (repaired), to measure what the network contributes"
            " (the answer's model.allocated_by says whose proposal was served)"
        ),
    )
    solve_concurrency: int = Field(
        default_factory=_default_solve_concurrency,
        ge=1,
        le=256,
        description="solves running at once; the others wait in a queue",
    )
    search_workers: int | None = Field(
        None,
        ge=0,
        le=256,
        description="helper search processes a time-limited request may run while fewer than "
        "solve_concurrency solves are in flight (unset: solve_concurrency - 1; 0: one core per "
        "request)",
    )
    max_queued_requests: int = Field(
        64, ge=0, description="solves waiting beyond solve_concurrency; more: 503 overloaded"
    )
    parse_processes: int = Field(
        1,
        ge=0,
        le=64,
        description=(
            "child processes that parse request bodies over 1 MiB, so a large body's JSON "
            "parse (~0.5 s for a 2,000-location matrix, holding the GIL) never stalls other "
            "requests; 0: on a worker thread of the server"
        ),
    )
    isolate_routing: bool = Field(
        True, description="run the native LKH solver in a child process (a crash costs one call)"
    )
    routing_timeout_s: float = Field(
        60.0, gt=0, description="a single routing call in the child process longer than this fails"
    )
    routing_worker_max_calls: int = Field(
        2000, ge=1, description="an LKH worker process is replaced after this many calls"
    )
    routing_worker_max_rss_mib: float = Field(
        512.0, gt=0, description="an LKH worker process above this resident memory is replaced"
    )
    solve_params: Path | None = Field(
        None,
        description="TOML file of search and LKH parameters ([search], [lkh]); unset: defaults",
    )
    readiness_ttl_s: float = Field(
        10.0, ge=0, description="/readyz re-runs its tiny allocation at most this often"
    )

    data_dir: Path = Field(
        default_factory=_default_data_dir,
        description="where the default SQLite job store keeps its file (jobs.sqlite3)",
    )
    job_store: str | None = Field(
        None,
        description=(
            "the job store: sqlite:///<path> (one server) or postgresql://... (replicas); "
            "unset: sqlite in data_dir"
        ),
    )
    job_workers: int = Field(1, ge=0, le=64, description="jobs this process solves at once")
    max_queued_jobs: int = Field(1000, ge=0, description="queued jobs beyond: 503 overloaded")
    max_job_time_limit_ms: int = Field(
        600_000, ge=0, description="cap on a job's options.time_limit_ms; above it: 422"
    )
    job_ttl_s: float = Field(
        86_400.0, gt=0, description="finished jobs are kept this long, then 404 job_expired"
    )
    job_lease_s: float = Field(
        15.0, gt=0, description="a replica that stops renewing a job's lease this long loses it"
    )
    job_heartbeat_s: float = Field(
        0.5, gt=0, description="lease renewal, progress write and cancel check of running jobs"
    )
    job_poll_s: float = Field(1.0, gt=0, description="idle job workers look for jobs this often")

    @property
    def job_store_url(self) -> str:
        if self.job_store:
            return self.job_store
        return f"sqlite://{(self.data_dir / 'jobs.sqlite3').resolve()}"

    @field_validator("api_key", mode="before")
    @classmethod
    def _empty_key_means_none(cls, value: object) -> object:
        # ``GNPN_API_KEY=`` in a compose file means "no key", not "the empty key".
        return None if value in ("", None) else value


def load_settings() -> ApiSettings:
    """Read the environment now, warning about ``GNPN_*`` variables that match no setting."""
    from_environment: dict[str, Any] = {}  # every value comes from GNPN_* variables
    settings = ApiSettings(**from_environment)
    known = {ENV_PREFIX + name.upper() for name in ApiSettings.model_fields}
    unknown = sorted(k for k in os.environ if k.startswith(ENV_PREFIX) and k.upper() not in known)
    if unknown:
        logger.warning("ignoring unknown settings %s (a typo?)", ", ".join(unknown))
    return settings
