"""The route viewer: one static page (``GET /``), its two assets (``/ui/viewer.js``,
``/ui/viewer.css``) and the bundled example requests (``/ui/examples``), all shipped as package
data in ``service/api/ui``.

Nothing here holds data or solves anything: the page calls ``POST /allocate`` like any client,
so the API key (when configured) guards only that call, and the page and its assets are open.
Every response carries a strict Content-Security-Policy (no inline script or style, nothing
from another origin), so the ids the page shows can never run as code. The routes are left out
of the OpenAPI spec: they are not part of the API contract.
"""

from __future__ import annotations

import json
import re
from functools import cache
from importlib.resources import files

from fastapi import APIRouter
from fastapi.responses import Response

from .errors import ApiError

CONTENT_SECURITY_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
    "connect-src 'self'; object-src 'none'; frame-ancestors 'none'; base-uri 'none'; "
    "form-action 'none'"
)
SECURITY_HEADERS = {
    "content-security-policy": CONTENT_SECURITY_POLICY,
    "x-content-type-options": "nosniff",
    "x-frame-options": "DENY",
    "referrer-policy": "no-referrer",
    # The page is small and changes with the package: always revalidate.
    "cache-control": "no-cache",
}

# The only files served, by URL name: nothing else under ui/ is reachable.
ASSETS = {
    "viewer.js": "text/javascript; charset=utf-8",
    "viewer.css": "text/css; charset=utf-8",
}
_EXAMPLE_NAME = re.compile(r"^[a-z0-9_-]{1,64}$")

router = APIRouter(include_in_schema=False)


def _ui_file(name: str) -> bytes:
    return files("service.api").joinpath("ui", name).read_bytes()


@cache
def _asset(name: str) -> bytes:
    return _ui_file(name)


@cache
def example_names() -> tuple[str, ...]:
    """The bundled examples (``service/api/ui/examples/*.json``), sorted by name."""
    folder = files("service.api").joinpath("ui", "examples")
    names = (entry.name for entry in folder.iterdir() if entry.name.endswith(".json"))
    return tuple(sorted(name.removesuffix(".json") for name in names))


def _respond(content: bytes, media_type: str) -> Response:
    return Response(content, media_type=media_type, headers=SECURITY_HEADERS)


@router.api_route("/", methods=["GET", "HEAD"])
async def viewer_page() -> Response:
    return _respond(_asset("index.html"), "text/html; charset=utf-8")


@router.api_route("/ui/examples", methods=["GET", "HEAD"])
async def list_examples() -> Response:
    content = json.dumps({"examples": list(example_names())}).encode()
    return _respond(content, "application/json")


@router.api_route("/ui/examples/{name}", methods=["GET", "HEAD"])
async def get_example(name: str) -> Response:
    """The example's file as shipped, byte for byte (the page shows it as written)."""
    if not _EXAMPLE_NAME.match(name) or name not in example_names():
        raise ApiError(404, "not_found", f"no bundled example named {name!r}")
    return _respond(_asset(f"examples/{name}.json"), "application/json")


@router.api_route("/ui/{asset}", methods=["GET", "HEAD"])
async def get_asset(asset: str) -> Response:
    media_type = ASSETS.get(asset)
    if media_type is None:
        raise ApiError(404, "not_found", f"no viewer asset named {asset!r}")
    return _respond(_asset(asset), media_type)
