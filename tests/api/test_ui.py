"""The route viewer's HTTP side: the page, its assets, the bundled examples, the headers."""

from __future__ import annotations

import fnmatch
import re
import tomllib

import pytest

from service.api import create_app
from service.api.ui_routes import CONTENT_SECURITY_POLICY

from .helpers import REPO, allocate_body, assert_problem, heuristic_loader

UI_DIR = REPO / "service" / "api" / "ui"
EXAMPLES_DIR = REPO / "examples"

EXPECTED_CSP = {
    "default-src": ["'self'"],
    "script-src": ["'self'"],
    "style-src": ["'self'"],
    "img-src": ["'self'", "data:", "blob:"],
    "connect-src": ["'self'"],
    "object-src": ["'none'"],
    "frame-ancestors": ["'none'"],
    "base-uri": ["'none'"],
    "form-action": ["'none'"],
}
UI_URLS = ["/", "/ui/viewer.js", "/ui/viewer.css", "/ui/examples", "/ui/examples/multi_depot"]


def _directives(header: str) -> dict[str, list[str]]:
    parts = (directive.split() for directive in header.split(";") if directive.strip())
    return {name: values for name, *values in parts}


def test_page_carries_the_test_hooks_and_no_inline_code(client):
    """GET / is the shipped HTML with the stable ids, one external script, one stylesheet, and
    no inline script, style element, style attribute or event handler attribute."""
    response = client.get("/")
    assert response.status_code == 200
    assert response.headers["content-type"] == "text/html; charset=utf-8"
    html = response.text
    assert html == (UI_DIR / "index.html").read_text(encoding="utf-8")
    for hook in (
        'id="request"',
        'id="run"',
        'id="makespan"',
        'id="error"',
        'id="drawing"',
        'id="api-key"',
        'id="time-limit"',
        'id="weight"',
        'id="example"',
    ):
        assert html.count(hook) == 1, hook
    assert re.findall(r"<script[^>]*>", html) == ['<script src="ui/viewer.js" defer>']
    assert re.findall(r"<script[^>]*>(.*?)</script>", html, re.S) == [""]
    assert '<link rel="stylesheet" href="ui/viewer.css">' in html
    assert "<style" not in html and " style=" not in html
    assert not re.search(r"\son[a-z]+\s*=", html)  # no onclick= and the like
    assert "http://" not in html.replace('xmlns="http://www.w3.org/2000/svg"', "")
    assert "https://" not in html  # no CDN: the page works offline


@pytest.mark.parametrize("url", UI_URLS)
def test_every_viewer_response_has_a_strict_csp_and_nosniff(client, url):
    """The page, its assets and the examples: the exact CSP (nothing inline, nothing from
    elsewhere, no framing), nosniff, no referrer, no framing."""
    response = client.get(url)
    assert response.status_code == 200
    assert response.headers["content-security-policy"] == CONTENT_SECURITY_POLICY
    directives = _directives(response.headers["content-security-policy"])
    assert directives == EXPECTED_CSP
    assert "unsafe" not in response.headers["content-security-policy"]
    assert response.headers["x-content-type-options"] == "nosniff"
    assert response.headers["x-frame-options"] == "DENY"
    assert response.headers["referrer-policy"] == "no-referrer"


@pytest.mark.parametrize(
    ("name", "content_type"),
    [("viewer.js", "text/javascript; charset=utf-8"), ("viewer.css", "text/css; charset=utf-8")],
)
def test_assets_are_served_byte_for_byte_with_their_type(client, name, content_type):
    """/ui/viewer.js and /ui/viewer.css are the package's files with the right media type."""
    response = client.get(f"/ui/{name}")
    assert response.status_code == 200
    assert response.headers["content-type"] == content_type
    assert response.content == (UI_DIR / name).read_bytes()
    assert client.head(f"/ui/{name}").status_code == 200


@pytest.mark.parametrize(
    "url", ["/ui/index.html", "/ui/app.py", "/ui/..%2Fapp.py", "/ui/examples/..%2F..%2Fapp"]
)
def test_only_the_listed_assets_are_reachable(client, url):
    """Anything but the two assets and the bundled examples is a problem+json 404."""
    assert_problem(client.get(url), 404, "not_found")


def test_examples_are_listed_and_served_as_shipped(client):
    """/ui/examples lists the bundled examples by name (sorted); each is served byte for byte
    as application/json; an unknown name is a 404."""
    listed = client.get("/ui/examples")
    assert listed.headers["content-type"] == "application/json"
    names = listed.json()["examples"]
    assert names == [
        "mixed_fleet",
        "multi_depot",
        "shipments",
        "single_depot",
        "time_windows",
        "warehouse_fleet",
        "warehouse_one_way",
    ]
    for name in names:
        response = client.get(f"/ui/examples/{name}")
        assert response.status_code == 200
        assert response.headers["content-type"] == "application/json"
        assert response.content == (EXAMPLES_DIR / f"{name}.json").read_bytes()
    assert_problem(client.get("/ui/examples/no_such_example"), 404, "not_found")


def test_packaged_examples_are_identical_to_the_examples_folder():
    """service/api/ui/examples (shipped in the wheel) holds exactly examples/*.json, byte for
    byte: edit one, copy it to the other."""
    shipped = {path.name: path.read_bytes() for path in (UI_DIR / "examples").glob("*.json")}
    source = {path.name: path.read_bytes() for path in EXAMPLES_DIR.glob("*.json")}
    assert (
        sorted(shipped)
        == sorted(source)
        == [
            "mixed_fleet.json",
            "multi_depot.json",
            "shipments.json",
            "single_depot.json",
            "time_windows.json",
            "warehouse_fleet.json",
            "warehouse_one_way.json",
        ]
    )
    for name, content in source.items():
        assert shipped[name] == content, f"service/api/ui/examples/{name} differs from examples/"


def test_package_data_ships_every_viewer_file():
    """pyproject's package-data globs for service.api match every file under service/api/ui,
    so a non-editable install serves the page too."""
    config = tomllib.loads((REPO / "pyproject.toml").read_text())
    globs = config["tool"]["setuptools"]["package-data"]["service.api"]
    package = REPO / "service" / "api"
    files = [p.relative_to(package).as_posix() for p in UI_DIR.rglob("*") if p.is_file()]
    files = [f for f in files if "__pycache__" not in f]
    assert len(files) == 10  # index.html, viewer.js, viewer.css, 7 examples
    for name in files:
        assert any(fnmatch.fnmatch(name, pattern) for pattern in globs), name


def test_the_page_is_open_when_an_api_key_guards_allocate(make_client):
    """With GNPN_API_KEY set: the page, assets and examples answer 200 without a key; POST
    /allocate is 401 without it and 200 with the Bearer key."""
    with make_client(solver_loader=heuristic_loader(), api_key="s3cret") as client:
        for url in UI_URLS:
            assert client.get(url).status_code == 200, url
        body = allocate_body(num_tasks=6, num_robots=2)
        assert_problem(client.post("/allocate", json=body), 401, "unauthorized")
        answer = client.post("/allocate", json=body, headers={"Authorization": "Bearer s3cret"})
        assert answer.status_code == 200
        assert len(answer.json()["routes"]) == 2


def test_viewer_routes_stay_out_of_the_openapi_spec():
    """/ and /ui/... are not API operations: the spec lists only the API's paths."""
    paths = set(create_app().openapi()["paths"])
    assert paths == {
        "/allocate",
        "/jobs",
        "/jobs/{job_id}",
        "/healthz",
        "/readyz",
        "/models",
        "/metrics",
    }


def test_the_script_never_writes_html():
    """viewer.js writes client data only as text: no innerHTML, outerHTML,
    insertAdjacentHTML, document.write, eval or Function constructor."""
    script = (UI_DIR / "viewer.js").read_text(encoding="utf-8")
    for forbidden in (
        "innerHTML",
        "outerHTML",
        "insertAdjacentHTML",
        "document.write",
        "eval(",
        "new Function",
        "http://",
        "https://",
    ):
        assert forbidden not in script.replace('"http://www.w3.org/2000/svg"', ""), forbidden
