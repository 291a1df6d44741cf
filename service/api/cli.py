"""``gnpn serve`` (uvicorn with the app factory) and ``gnpn openapi`` (print the spec)."""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

# Imported by ``gnpn --help`` too: FastAPI, torch and uvicorn load only inside the commands.


def spec_json() -> str:
    """The OpenAPI spec exactly as committed in ``openapi/openapi.json``."""
    from .app import create_app

    return json.dumps(create_app().openapi(), indent=2, ensure_ascii=False) + "\n"


def _openapi(args: argparse.Namespace) -> int:
    text = spec_json()
    if args.output:
        Path(args.output).write_text(text)
    else:
        sys.stdout.write(text)
    return 0


def _prepare_multiprocess_metrics(workers: int) -> None:
    from .metrics import MULTIPROCESS_ENV

    directory = os.environ.get(MULTIPROCESS_ENV)
    if not directory and workers > 1:
        # Several workers: every worker writes its metric values to files here and a scrape
        # of any one of them sums up all (prometheus-client's multiprocess mode). Set before
        # the workers start, because prometheus-client reads it at import.
        directory = tempfile.mkdtemp(prefix="gnpn-metrics-")
        os.environ[MULTIPROCESS_ENV] = directory
    if directory:
        # Values of a previous run would be summed into this one's.
        Path(directory).mkdir(parents=True, exist_ok=True)
        for stale in Path(directory).glob("*.db"):
            stale.unlink()


def _exit_cleanly_after_graceful_stop() -> None:
    """Make a SIGTERM/SIGINT that uvicorn handled gracefully end with exit status 0.

    uvicorn drains in-flight requests on SIGTERM, runs the lifespan shutdown, restores the
    handlers that were installed before it started and then raises the signal again, so that
    the *previous* handler decides how the process ends. With the default handler that is
    death by signal (status 143), which supervisors report as a crash. This handler makes the
    re-raised signal a no-op, so ``uvicorn.run`` returns and the process exits 0.
    """
    import signal

    def graceful_stop_done(signum: int, frame: object) -> None:
        return None

    signal.signal(signal.SIGTERM, graceful_stop_done)
    signal.signal(signal.SIGINT, graceful_stop_done)


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from .logs import log_config

    if args.model is not None:
        # Settings are read by the app factory in each worker, from the environment.
        os.environ["GNPN_MODEL_PATH"] = str(Path(args.model).resolve())
    if args.params is not None:
        from ..solve_params import SolveParams

        SolveParams.from_toml(args.params)  # a bad file fails here, before any worker starts
        os.environ["GNPN_SOLVE_PARAMS"] = str(Path(args.params).resolve())
    _prepare_multiprocess_metrics(args.workers)
    _exit_cleanly_after_graceful_stop()
    uvicorn.run(
        "service.api.app:create_app",
        factory=True,
        host=args.host,
        port=args.port,
        workers=args.workers,
        log_config=log_config(args.log_level.upper()),
        access_log=False,  # the app writes its own structured access line per request
        timeout_graceful_shutdown=args.graceful_timeout,
        server_header=False,
    )
    return 0


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    serve = subparsers.add_parser("serve", help="serve the HTTP API with uvicorn")
    serve.add_argument("--host", default="127.0.0.1", help="bind address (default: loopback)")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument(
        "--workers", type=int, default=1, help="processes; each loads the model (default 1)"
    )
    serve.add_argument(
        "--model", default=None, help="checkpoint directory (default: GNPN_MODEL_PATH or shipped)"
    )
    serve.add_argument(
        "--params",
        default=None,
        help="TOML file of search and LKH parameters (sets GNPN_SOLVE_PARAMS; checked now)",
    )
    serve.add_argument("--log-level", default="info", choices=["debug", "info", "warning", "error"])
    serve.add_argument(
        "--graceful-timeout",
        type=float,
        default=None,
        help="on SIGTERM, wait at most this many seconds for in-flight requests (default: all)",
    )
    serve.set_defaults(func=_serve)

    openapi = subparsers.add_parser("openapi", help="print the OpenAPI spec as JSON")
    openapi.add_argument("--output", default=None, help="write to this file instead of stdout")
    openapi.set_defaults(func=_openapi)
