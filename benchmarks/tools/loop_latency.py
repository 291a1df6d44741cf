"""/healthz latency while 4 MiB bodies are posted: parsed on the event loop, a thread, a process.

A real server (uvicorn, the shipped model, default settings but routing in-process) runs in a
subprocess; two client threads post 4 MiB JSON bodies (5000 tasks and 501 robots: parsed and
validated in full, then refused with 413 too_many_robots) back to back while a third asks
/healthz every 20 ms. "on the loop" sets ``request_body.OFFLOAD_BYTES`` above the body size,
which is how FastAPI's own body parameter parsed it; "worker thread" parses it off the loop but
in the server's process (``GNPN_PARSE_PROCESSES=0``); the shipped default parses bodies over
``request_body.PROCESS_BYTES`` in a parse process.

    .venv/bin/python benchmarks/tools/loop_latency.py   # writes loop-latency.md
"""

from __future__ import annotations

import contextlib
import json
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator

import httpx
import numpy as np
from provenance import REPO, header, write

DURATION_S = 15.0


def big_body() -> bytes:
    """5000 tasks with 200-character ids and 501 robots, padded to 4 MiB: the largest body the
    server parses and validates in full (then 413, one robot over the cap)."""
    rng = np.random.default_rng(0)
    tasks = [
        {"id": f"{i:06d}" + "x" * 194, "location": p}
        for i, p in enumerate(rng.random((5000, 2)).tolist())
    ]
    robots = [{"id": f"robot-{j}", "depot": [0.5, 0.5]} for j in range(501)]
    body = {"robots": robots, "tasks": tasks}
    raw = json.dumps(body).encode()
    return raw + b" " * max(0, 4 * 1024 * 1024 - 64 - len(raw))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def served(setup: str = "", **settings: str) -> Iterator[str]:
    """A real server (uvicorn, the shipped model, routing in-process, one solve slot) in a
    subprocess, after the Python statement ``setup``; ``settings`` are extra GNPN_* values.
    Yields its URL once /readyz says ready."""
    port = free_port()
    code = (
        "import uvicorn; from service.api import request_body, create_app; "
        + (f"{setup}; " if setup else "")
        + f"uvicorn.run(create_app(), host='127.0.0.1', port={port}, log_level='warning')"
    )
    env = {"GNPN_ISOLATE_ROUTING": "false", "GNPN_SOLVE_CONCURRENCY": "1", "PATH": "/usr/bin"}
    env.update({f"GNPN_{k.upper()}": v for k, v in settings.items()})
    server = subprocess.Popen([sys.executable, "-c", code], cwd=REPO, env=env)
    try:
        url = f"http://127.0.0.1:{port}"
        wait_ready(url)
        yield url
    finally:
        server.terminate()
        server.wait(30)


def wait_ready(url: str) -> None:
    """Until /readyz says ready (at most a minute: the model loads first)."""
    for _ in range(600):
        try:
            if httpx.get(url + "/readyz", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise RuntimeError(f"{url} did not become ready within a minute")


def probe_while_posting(
    url: str,
    body: bytes,
    duration_s: float,
    expected_status: int,
    headers: dict[str, str] | None = None,
    posters: int = 2,
) -> dict[str, float]:
    """``posters`` clients post ``body`` (with ``headers``, default a JSON content type) back to
    back while another asks /healthz every 20 ms for ``duration_s``: how many bodies were
    posted, and the probe's latency percentiles (with no posters: the machine's noise floor)."""
    sent_headers = headers or {"content-type": "application/json"}
    stop = threading.Event()
    posted: list[int] = []

    def post() -> None:
        with httpx.Client(timeout=120) as client:
            while not stop.is_set():
                response = client.post(
                    url + "/allocate",
                    content=body,
                    headers=sent_headers,
                )
                posted.append(response.status_code)

    threads = [threading.Thread(target=post) for _ in range(posters)]
    for thread in threads:
        thread.start()
    latencies = []
    with httpx.Client(timeout=60) as client:
        end = time.perf_counter() + duration_s
        while time.perf_counter() < end:
            began = time.perf_counter()
            assert client.get(url + "/healthz").status_code == 200
            latencies.append((time.perf_counter() - began) * 1e3)
            time.sleep(0.02)
    stop.set()
    for thread in threads:
        thread.join()
    assert set(posted) == ({expected_status} if posters else set()), set(posted)
    values = np.array(latencies)
    return {
        "bodies": len(posted),
        "probes": len(values),
        "p50": float(np.percentile(values, 50)),
        "p99": float(np.percentile(values, 99)),
        "max": float(values.max()),
    }


def measure(offload_bytes: int, parse_processes: int | None, body: bytes) -> dict[str, float]:
    settings = {} if parse_processes is None else {"parse_processes": str(parse_processes)}
    with served(f"request_body.OFFLOAD_BYTES = {offload_bytes}", **settings) as url:
        return probe_while_posting(url, body, DURATION_S, expected_status=413)


def main() -> int:
    body = big_body()
    rows = [
        "| parsing | 4 MiB bodies posted | /healthz probes | p50 ms | p99 ms | max ms |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    from service.api.request_body import OFFLOAD_BYTES

    for label, offload, processes in (
        ("on the event loop (FastAPI's way)", 1 << 40, 0),
        ("on a worker thread (parse_processes=0)", OFFLOAD_BYTES, 0),
        ("in the parse process (shipped)", OFFLOAD_BYTES, None),
    ):
        r = measure(offload, processes, body)
        rows.append(
            f"| {label} | {r['bodies']} | {r['probes']} | {r['p50']:.1f} | {r['p99']:.1f} | "
            f"{r['max']:.1f} |"
        )
        print(rows[-1], flush=True)
    lines = header(
        "/healthz latency while 4 MiB bodies are posted", "benchmarks/tools/loop_latency.py"
    )
    lines += [
        f"Body: {len(body)} bytes, 5000 tasks, 501 robots (parsed and validated, then 413); "
        f"two posting clients back to back, /healthz every 20 ms for {DURATION_S:.0f} s.",
        "",
        *rows,
    ]
    print(write("loop-latency.md", lines).read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
