"""The app factory: the one place that wires settings, solve service, routes, errors, middleware."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from importlib.metadata import PackageNotFoundError, version
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from .errors import PROBLEM_MEDIA_TYPE, install_error_handlers
from .job_routes import contract_router as job_contract_router
from .job_routes import router as job_router
from .job_schemas import spec_with_job_limits
from .job_service import JobService
from .mapping import spec_with_limits
from .metrics import ApiMetrics
from .middleware import BodySizeLimitMiddleware, RequestContextMiddleware
from .parse_process import ParseProcesses
from .routes import contract_router, router
from .settings import ApiSettings, load_settings
from .solve_service import SolverLoader, SolveService, load_default_solver
from .ui_routes import router as ui_router

TITLE = "gnPN allocation service"
DESCRIPTION = (
    "Multi-robot task allocation (min-max multiple TSP): the gnPN graph-RL allocator, one LKH "
    "tour per robot and an optional time-boxed search. Errors are RFC 9457 problem+json with a "
    "stable `code`."
)


def _package_version() -> str:
    try:
        return version("gnpn")
    except PackageNotFoundError:  # running from a source tree that was never installed
        return "0.0.0"


def _finish_spec(spec: dict[str, Any]) -> dict[str, Any]:
    """File every error response under application/problem+json, the type it is sent with, and
    mark Bearer auth as optional: whether a deployment needs the key is a setting."""
    for operation_by_method in spec.get("paths", {}).values():
        for operation in operation_by_method.values():
            if operation.get("security"):
                operation["security"] = [*operation["security"], {}]
            for status, response in operation.get("responses", {}).items():
                content = response.get("content", {})
                if status.isdigit() and int(status) >= 400 and "application/json" in content:
                    content[PROBLEM_MEDIA_TYPE] = content.pop("application/json")
    return spec


def create_app(
    settings: ApiSettings | None = None, *, solver_loader: SolverLoader | None = None
) -> FastAPI:
    """``settings`` default to the environment (read now, not at import); ``solver_loader``
    (called once, in the lifespan, on a worker thread) defaults to the shipped checkpoint."""
    settings = settings or load_settings()
    metrics = ApiMetrics()
    solve_service = SolveService(settings, solver_loader or load_default_solver, metrics)
    job_service = JobService(settings, solve_service, metrics)
    parse_processes = (
        ParseProcesses(settings.parse_processes) if settings.parse_processes > 0 else None
    )

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        await solve_service.start()
        await job_service.start()
        try:
            yield
        finally:
            await job_service.stop()  # running jobs go back to the queue first
            await solve_service.stop()
            if parse_processes is not None:
                parse_processes.close()
            metrics.close()

    app = FastAPI(
        title=TITLE,
        description=DESCRIPTION,
        version=_package_version(),
        lifespan=lifespan,
        # The committed openapi/openapi.json is the reference; interactive docs stay available.
        docs_url="/docs",
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.metrics = metrics
    app.state.solve_service = solve_service
    app.state.job_service = job_service
    app.state.parse_processes = parse_processes
    app.include_router(router)
    app.include_router(job_router)
    app.include_router(ui_router)  # the route viewer page at /, left out of the spec
    install_error_handlers(app)
    # Added innermost first: RequestContext wraps BodySizeLimit, so a 413 is logged and counted.
    app.add_middleware(BodySizeLimitMiddleware, max_bytes=settings.max_body_bytes)
    app.add_middleware(RequestContextMiddleware, metrics=metrics)

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = _finish_spec(
                get_openapi(
                    title=app.title,
                    version=app.version,
                    description=app.description,
                    routes=[*contract_router.routes, *job_contract_router.routes, *app.routes],
                ),
            )
            # The served spec states this deployment's caps (the committed one, the defaults).
            spec_with_limits(app.openapi_schema, solve_service.limits)
            spec_with_job_limits(app.openapi_schema, job_service.limits)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app
