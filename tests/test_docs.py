"""The README and docs/: every relative link and #anchor resolves, and the README's curl example
still answers as printed (the shipped model, fast path, fixed seed)."""

from __future__ import annotations

import json
import re
import shlex
import unicodedata
import warnings
from collections.abc import Iterator
from decimal import Decimal
from pathlib import Path
from typing import Any

import pytest

from service.api import create_app
from service.api.settings import ApiSettings
from service.factory import DEFAULT_MODEL_PATH

with warnings.catch_warnings():
    # Starlette suggests httpx2 for its TestClient; httpx is what this project pins.
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
DOCS = sorted([README, *(REPO / "docs").glob("**/*.md")])

#: What the README prints in place of a value that legitimately varies (computing times).
ELIDED = "…"

FENCE = re.compile(r"^(```|~~~)")
INLINE_CODE = re.compile(r"`+[^`]*`+")
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")


def _prose_lines(text: str) -> Iterator[tuple[int, str]]:
    """Line number and text of every line outside fenced code blocks."""
    fenced = False
    for number, line in enumerate(text.splitlines(), start=1):
        if FENCE.match(line.lstrip()):
            fenced = not fenced
            continue
        if not fenced:
            yield number, line


def github_slug(heading: str) -> str:
    """GitHub's anchor for a heading (github-slugger): the rendered text lower-cased, every
    character that is not a letter, mark, number, connector, space or hyphen dropped, spaces
    turned into hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link reads as its text
    text = text.replace("`", "").replace("*", "")
    kept = []
    for char in text.lower():
        category = unicodedata.category(char)
        if char in " -" or category[0] in "LMN" or category == "Pc":
            kept.append("-" if char == " " else char)
    return "".join(kept)


def anchors(path: Path) -> set[str]:
    """Every heading anchor of a markdown file, with GitHub's -1, -2 suffixes for repeats."""
    seen: dict[str, int] = {}
    result = set()
    for _, line in _prose_lines(path.read_text(encoding="utf-8")):
        match = HEADING.match(line)
        if not match:
            continue
        slug = github_slug(match.group(2))
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        result.add(slug if count == 0 else f"{slug}-{count}")
    return result


def links(path: Path) -> Iterator[tuple[int, str]]:
    """Line number and target of every markdown link and image outside code."""
    for number, line in _prose_lines(path.read_text(encoding="utf-8")):
        for match in LINK.finditer(INLINE_CODE.sub("", line)):
            yield number, match.group(1)


def broken_links(path: Path) -> list[str]:
    problems = []
    for number, target in links(path):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # https:, mailto:: not ours to check
            continue
        file_part, _, anchor = target.partition("#")
        resolved = (path.parent / file_part).resolve() if file_part else path
        where = f"{path.relative_to(REPO)}:{number}: {target}"
        if not resolved.exists():
            problems.append(f"{where} (no such file)")
        elif not resolved.is_relative_to(REPO):
            problems.append(f"{where} (outside the repository)")
        elif anchor and resolved.suffix == ".md" and anchor not in anchors(resolved):
            problems.append(f"{where} (no heading with that anchor)")
    return problems


def test_github_slugs_follow_githubs_rules():
    """Headings with code, punctuation, slashes and non-ASCII get GitHub's anchors."""
    assert github_slug("POST /allocate") == "post-allocate"
    assert github_slug("Matrix sets (group `matrix`)") == "matrix-sets-group-matrix"
    assert github_slug("Real fleets: ends, speeds") == "real-fleets-ends-speeds"
    assert github_slug("Offline solving: gnpn solve") == "offline-solving-gnpn-solve"
    assert github_slug("Quality versus budget: does it matter?") == (
        "quality-versus-budget-does-it-matter"
    )
    assert github_slug("time_limit_ms and **bold** [a link](x.md)") == (
        "time_limit_ms-and-bold-a-link"
    )
    assert github_slug("Größe → n") == "größe--n"


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_and_anchor_resolves(path: Path):
    """Each relative link of README.md and docs/*.md names a file in the repository and, for a
    markdown file, one of its headings."""
    assert broken_links(path) == []


def test_the_link_checker_reports_what_is_broken(tmp_path: Path, monkeypatch):
    """A missing file, a missing anchor and a link out of the repository are reported; a good
    link, an anchor of the same file and links inside code are not."""
    monkeypatch.setattr(f"{__name__}.REPO", tmp_path)
    (tmp_path / "other.md").write_text("# Other\n\n## A section\n")
    page = tmp_path / "page.md"
    page.write_text(
        "# Page\n\n## Here\n\n[ok](other.md#a-section) [self](#here) `[code](nowhere.md)`\n"
        "[gone](missing.md) [bad anchor](other.md#nope) [out](../x.md) [web](https://x.org)\n"
        "```\n[fenced](nowhere.md)\n```\n"
    )
    (tmp_path.parent / "x.md").write_text("x")
    problems = broken_links(page)
    assert [p.split(": ", 1)[1] for p in problems] == [
        "missing.md (no such file)",
        "other.md#nope (no heading with that anchor)",
        "../x.md (outside the repository)",
    ]


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(REPO)))
def test_no_reference_outside_the_repository_or_to_issue_numbers(path: Path):
    """Nothing in README.md or docs/ points at ../shared or at an issue number."""
    text = path.read_text(encoding="utf-8")
    assert "../shared" not in text
    assert not re.search(r"\bissues?\s*#?\d+", text, flags=re.IGNORECASE)
    assert not re.search(r"(?<![\w&/])#\d+\b", text)


def test_the_readme_stays_a_five_minute_read():
    """README.md holds at most 250 lines; the details live in docs/."""
    assert len(README.read_text(encoding="utf-8").splitlines()) <= 250


# ---------------------------------------------------------------- the README's curl example


def readme_example(containing: str = "", path: Path = README) -> tuple[bytes, str]:
    """The body the README's (or ``path``'s) first curl (whose command holds ``containing``)
    sends, its exact bytes, and the answer printed after it."""
    text = path.read_text(encoding="utf-8")
    blocks = re.findall(r"^```(\w*)\n(.*?)^```", text, flags=re.MULTILINE | re.DOTALL)
    curls = [
        i
        for i, (language, code) in enumerate(blocks)
        if language == "bash" and "curl" in code and "/allocate" in code and containing in code
    ]
    assert curls, f"{path.name} has no ```bash curl to /allocate holding {containing!r}"
    index = curls[0]
    code = blocks[index][1]
    words = shlex.split(code.replace("\\\n", " "), comments=True)
    body: bytes | None = None
    for flag, value in zip(words, words[1:], strict=False):
        if flag in ("-d", "--data", "--data-binary"):
            body = (REPO / value[1:]).read_bytes() if value.startswith("@") else value.encode()
            if flag != "--data-binary":  # curl -d drops carriage returns and newlines
                body = body.replace(b"\r", b"").replace(b"\n", b"")
    assert body is not None, f"the README's curl sends no body: {code}"
    answers = [code for language, code in blocks[index + 1 :] if language == "json"]
    assert answers, "no ```json block (the printed answer) after the README's curl"
    return body, answers[0]


def parse_printed(printed: str) -> Any:
    """The printed answer as JSON, numbers kept as Decimal (their printed precision) and each
    elided value as the string ELIDED."""
    return json.loads(printed.replace(ELIDED, json.dumps(ELIDED)), parse_float=Decimal)


def mismatches(printed: Any, actual: Any, where: str = "") -> list[str]:
    """Where the answer differs from the printed one: numbers to the printed precision (a
    printed 79.7832 matches 79.78321…), ids, lists and every printed key exactly; an elided
    value matches anything."""
    if printed == ELIDED:
        return []
    if isinstance(printed, dict):
        if not isinstance(actual, dict):
            return [f"{where}: printed an object, got {actual!r}"]
        found = []
        for key, value in printed.items():
            if key not in actual:
                found.append(f"{where}/{key}: printed, but not in the answer")
            else:
                found += mismatches(value, actual[key], f"{where}/{key}")
        return found
    if isinstance(printed, list):
        if not isinstance(actual, list) or len(actual) != len(printed):
            return [f"{where}: printed {printed!r}, got {actual!r}"]
        found = []
        for i, (p, a) in enumerate(zip(printed, actual, strict=True)):
            found += mismatches(p, a, f"{where}/{i}")
        return found
    if isinstance(printed, Decimal):
        exponent = printed.as_tuple().exponent
        assert isinstance(exponent, int)
        half_unit = 0.5 * 10.0**exponent
        close = (
            isinstance(actual, int | float) and abs(actual - float(printed)) <= half_unit * 1.000001
        )
        return [] if close else [f"{where}: printed {printed}, got {actual!r}"]
    if printed != actual:
        return [f"{where}: printed {printed!r}, got {actual!r}"]
    return []


def format_answer(answer: dict) -> str:
    """An answer in the README's layout: one route per two lines, lengths to 4 decimals,
    arrival times to 2, computing times elided. Printed when the README is stale."""

    def num(value: float, places: int) -> str:
        return f"{value:.{places}f}"

    lines = ['{"routes": [']
    for k, route in enumerate(answer["routes"]):
        arrivals = ", ".join(num(t, 2) for t in route["arrival_times"])
        lines.append(
            f'  {{"robot_id": {json.dumps(route["robot_id"])}, '
            f'"task_ids": {json.dumps(route["task_ids"])},'
        )
        comma = "," if k + 1 < len(answer["routes"]) else ""
        lines.append(
            f'   "length": {num(route["length"], 4)}, "duration": {num(route["duration"], 4)}, '
            f'"arrival_times": [{arrivals}]}}{comma}'
        )
    summary = ", ".join(f'"{k}": {num(v, 4)}' for k, v in answer["summary"].items())
    times = ", ".join(f'"{k}": {ELIDED}' for k in answer["computing_times"])
    lines += [
        " ],",
        f' "unassigned": {json.dumps(answer["unassigned"])},',
        f' "summary": {{{summary}}},',
        f' "model": {json.dumps(answer["model"])},',
        f' "computing_times": {{{times}}}}}',
    ]
    return "\n".join(lines)


def test_printed_numbers_match_to_their_printed_precision():
    """The comparison rounds to what is printed, no finer and no coarser, and sees a missing key,
    a wrong id and a list of another length; an elided value matches anything."""
    printed = parse_printed('{"a": 79.7832, "b": [1, 2], "c": "x", "t": {"ms": …}}')
    assert mismatches(printed, {"a": 79.78321159, "b": [1, 2], "c": "x", "t": {"ms": 8.9}}) == []
    assert mismatches(printed, {"a": 79.7838, "b": [1, 2], "c": "x", "t": {}}) == [
        "/a: printed 79.7832, got 79.7838",
        "/t/ms: printed, but not in the answer",
    ]
    assert mismatches(printed, {"a": 79.7832, "b": [1], "c": "y", "t": {"ms": 1}}) == [
        "/b: printed [1, 2], got [1]",
        "/c: printed 'x', got 'y'",
    ]


@pytest.mark.parametrize(
    ("containing", "path"),
    [("", README), ('"shipments"', README), ('"carrying"', REPO / "docs" / "deliveries.md")],
)
def test_the_readme_curl_example_answers_as_printed(containing, path):
    """The README's curl body (the first one, and the one of its deliveries section) and the
    re-planning one of docs/deliveries.md, sent to the app with the shipped model (fast path,
    its fixed seed), get the printed answer: ids, routes, lengths, arrival times, steps,
    summary and model, as far as printed."""
    body, printed = readme_example(containing, path)
    request = json.loads(body)
    assert request.get("options", {}).get("time_limit_ms", 0) == 0, "the example is the fast path"
    assert "seed" in request.get("options", {}), "the example fixes its seed"
    settings = ApiSettings(
        model_path=DEFAULT_MODEL_PATH,
        isolate_routing=False,
        solve_concurrency=1,
        search_workers=0,
    )
    with TestClient(create_app(settings)) as client:
        response = client.post(
            "/allocate", content=body, headers={"content-type": "application/json"}
        )
    assert response.status_code == 200, response.text
    answer = response.json()
    found = mismatches(parse_printed(printed), answer)
    assert found == [], (
        f"{path.name}'s curl example no longer answers as printed:\n"
        + "\n".join(found)
        + "\nThe answer now reads, in the README's layout:\n"
        + format_answer(answer)
    )
