"""Checks the gnpn image against real containers (run by deploy/docker/test-image.sh).

Standard library only, so that it runs with any python3 on the host. Every container publishes
its port on 127.0.0.1 only and is removed at the end. Prints one "PASS ..." or "FAIL ..." line
per check and a closing "docker-test: N passed, M failed"; exits 1 when any check failed.

    python3 deploy/docker/check_image.py [--image gnpn:latest] [--build] [--measure-memory]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
import uuid
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = json.loads((REPO / "examples" / "single_depot.json").read_text())
DEPLOYMENT = REPO / "deploy" / "kubernetes" / "deployment.yaml"
API_KEY = "secret"
#: What every container of the checks gets: a read-only root file system and a small /tmp.
READ_ONLY = ["--read-only", "--tmpfs", "/tmp:rw,noexec,nosuid,nodev,size=64m"]

passed: list[str] = []
failed: list[str] = []


def report(ok: bool, what: str, detail: str = "") -> bool:
    line = f"{'PASS' if ok else 'FAIL'} {what}" + (f": {detail}" if detail else "")
    print(line, flush=True)
    (passed if ok else failed).append(what)
    return ok


def info(text: str) -> None:
    print(f"INFO {text}", flush=True)


def docker(*args: str, timeout: float = 120, check: bool = True) -> str:
    done = subprocess.run(
        ["docker", *args], capture_output=True, text=True, timeout=timeout, check=False
    )
    if check and done.returncode != 0:
        raise RuntimeError(f"docker {' '.join(args)}: {done.stderr.strip() or done.stdout}")
    return done.stdout.strip()


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def http(
    method: str,
    url: str,
    body: object | None = None,
    headers: dict[str, str] | None = None,
    timeout: float = 60,
) -> tuple[int, bytes]:
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(url, data=data, method=method, headers=dict(headers or {}))
    if data is not None:
        request.add_header("Content-Type", "application/json")
    try:
        with urllib.request.urlopen(request, timeout=timeout) as response:
            return response.status, response.read()
    except urllib.error.HTTPError as error:
        return error.code, error.read()


class Container:
    """``docker run -d`` of the image with its port on 127.0.0.1; removed by ``remove()``."""

    def __init__(self, image: str, *run_args: str, command: tuple[str, ...] = ()) -> None:
        self.port = free_port()
        self.name = f"gnpn-check-{uuid.uuid4().hex[:8]}"
        self.url = f"http://127.0.0.1:{self.port}"
        docker(
            "run",
            "-d",
            "--name",
            self.name,
            "-p",
            f"127.0.0.1:{self.port}:8000",
            *run_args,
            image,
            *command,
        )

    def wait_ready(self, timeout: float = 600) -> float:
        # only catches a hang: under load, loading the model alone once took 167 s
        start = time.monotonic()
        while time.monotonic() - start < timeout:
            try:
                if http("GET", self.url + "/readyz", timeout=10)[0] == 200:
                    return time.monotonic() - start
            except OSError:
                pass
            if docker("inspect", "-f", "{{.State.Running}}", self.name) != "true":
                break
            time.sleep(0.5)
        raise RuntimeError(f"{self.name} not ready; its log ends:\n{self.logs()}")

    def exec(self, *command: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            ["docker", "exec", self.name, *command], capture_output=True, text=True, timeout=60
        )

    def state(self, field: str) -> str:
        return docker("inspect", "-f", "{{" + field + "}}", self.name)

    def logs(self, lines: int = 30) -> str:
        done = subprocess.run(
            ["docker", "logs", "--tail", str(lines), self.name], capture_output=True, text=True
        )
        return (done.stdout + done.stderr).strip()

    def memory(self) -> tuple[float, float | None]:
        """(current usage as docker stats shows it, peak usage from the cgroup) in MiB."""
        usage = docker("stats", "--no-stream", "--format", "{{.MemUsage}}", self.name)
        current = _mib(usage.split("/")[0].strip())
        container_id = self.state(".Id")
        for peak_file in (
            f"/sys/fs/cgroup/memory/docker/{container_id}/memory.max_usage_in_bytes",
            f"/sys/fs/cgroup/system.slice/docker-{container_id}.scope/memory.peak",
            f"/sys/fs/cgroup/docker/{container_id}/memory.peak",
        ):
            try:
                return current, int(Path(peak_file).read_text()) / 2**20
            except OSError:
                continue
        return current, None

    def remove(self) -> None:
        subprocess.run(["docker", "rm", "-f", self.name], capture_output=True, timeout=60)


def _mib(text: str) -> float:
    number, unit = re.fullmatch(r"([\d.]+)\s*([KMG]i?B|B)", text).groups()
    scale = {"B": 2**-20, "KiB": 2**-10, "kB": 1e3 / 2**20, "MiB": 1, "MB": 1e6 / 2**20}
    scale |= {"GiB": 1024, "GB": 1e9 / 2**20}
    return float(number) * scale.get(unit, 1)


def bearer(key: str = API_KEY) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


def routes_per_robot(status: int, body: bytes, request: dict) -> tuple[bool, str]:
    if status != 200:
        return False, f"status {status}: {body[:300]!r}"
    answer = json.loads(body)
    robots = [robot["id"] for robot in request["robots"]]
    got = [route["robot_id"] for route in answer["routes"]]
    tasks = sorted(task for route in answer["routes"] for task in route["task_ids"])
    ok = got == robots and tasks == sorted(task["id"] for task in request["tasks"])
    return (
        ok,
        f"{len(got)} routes for {len(robots)} robots, makespan {answer['summary']['makespan']:.2f}",
    )


def kubernetes_memory_limit_mib() -> float | None:
    """The memory limit of deploy/kubernetes/deployment.yaml (a plain regex: no YAML here)."""
    try:
        text = DEPLOYMENT.read_text()
    except OSError:
        return None
    match = re.search(r"limits:\s*\n(?:\s+\w+:.*\n)*?\s+memory:\s*\"?(\d+)(Mi|Gi)", text)
    if not match:
        return None
    return int(match.group(1)) * (1024 if match.group(2) == "Gi" else 1)


# ---------------------------------------------------------------------------------------------


def check_build() -> bool:
    """deploy/docker/build-image.sh, its output in a log; its summary lines shown."""
    log_path = Path(os.environ.get("TMPDIR", "/tmp")) / "gnpn-docker-build.log"
    start = time.monotonic()
    with log_path.open("w") as log:
        done = subprocess.run(
            ["bash", str(REPO / "deploy/docker/build-image.sh")],
            stdout=log,
            stderr=subprocess.STDOUT,
            timeout=1800,
        )
    lines = log_path.read_text(errors="replace").splitlines()
    for line in lines if done.returncode == 0 else lines[-40:]:
        if done.returncode != 0 or line.startswith("[gnpn-docker]"):
            print(line, flush=True)
    return report(
        done.returncode == 0,
        "make docker-image builds the image",
        f"{time.monotonic() - start:.0f} s, exit status {done.returncode}, log {log_path}",
    )


def check_single_worker(image: str) -> None:
    """Read-only root fs, API key from -e, health check, non-root, allocate, drain on stop."""
    container = Container(
        image,
        *READ_ONLY,
        "-e",
        f"GNPN_API_KEY={API_KEY}",
        "--health-interval",
        "2s",
        "--health-timeout",
        "5s",
        "--health-start-period",
        "120s",
    )
    try:
        seconds = container.wait_ready()
        report(
            True,
            "GET /readyz is 200 under --read-only with a tmpfs /tmp",
            f"ready {seconds:.1f} s after docker run",
        )

        ok, detail = routes_per_robot(
            *http("POST", container.url + "/allocate", EXAMPLE, bearer()), EXAMPLE
        )
        report(
            ok, "POST /allocate examples/single_depot.json is 200 with a route per robot", detail
        )

        status, _ = http("POST", container.url + "/allocate", EXAMPLE)
        wrong, _ = http("POST", container.url + "/allocate", EXAMPLE, bearer("wrong"))
        report(
            status == 401 and wrong == 401,
            "GNPN_API_KEY from docker run -e takes effect",
            f"no key: {status}, wrong key: {wrong}, 'Bearer {API_KEY}': 200 above",
        )

        uid = container.exec("id", "-u").stdout.strip()
        status_file = container.exec("cat", "/proc/1/status").stdout
        pid1 = re.search(r"^Uid:\s+(\d+)", status_file, re.M)
        pid1_uid = pid1.group(1) if pid1 else "?"
        report(
            uid == "10001" and pid1_uid == "10001",
            "the service runs as non-root uid 10001",
            f"docker exec id -u: {uid}, PID 1 Uid: {pid1_uid}",
        )

        root_write = container.exec("touch", "/app/probe")
        tmp_write = container.exec("touch", "/tmp/probe")
        report(
            root_write.returncode != 0
            and "Read-only" in root_write.stderr
            and tmp_write.returncode == 0,
            "the root file system is read-only and /tmp (tmpfs) is writable",
            root_write.stderr.strip(),
        )

        health, start = "", time.monotonic()
        while time.monotonic() - start < 90:
            health = container.state(".State.Health.Status")
            if health in ("healthy", "unhealthy"):
                break
            time.sleep(1)
        report(
            health == "healthy",
            "the image's HEALTHCHECK turns healthy",
            f"{health} after {time.monotonic() - start:.0f} s (--health-interval 2s)",
        )

        current, peak = container.memory()
        limit = kubernetes_memory_limit_mib()
        report(
            peak is not None and limit is not None and peak < limit,
            "the container's memory stays under the Kubernetes limit",
            f"now {current:.0f} MiB, peak {peak or 0:.0f} MiB, limit {limit or 0:.0f} MiB",
        )

        check_drain(container)
    finally:
        container.remove()


def check_drain(container: Container) -> None:
    request = {**EXAMPLE, "options": {"time_limit_ms": 2000, "seed": 0}}
    answer: dict[str, object] = {}

    def call() -> None:
        start = time.monotonic()
        try:
            answer["status"], answer["body"] = http(
                "POST", container.url + "/allocate", request, bearer(), timeout=60
            )
        except OSError as error:
            answer["status"], answer["body"] = f"no answer ({error})", b""
        answer["seconds"] = time.monotonic() - start

    client = threading.Thread(target=call)
    client.start()
    # Stop once the request is admitted (it then refines for 2 s): a fixed sleep could stop
    # the container before a loaded machine even sent it. The bound only catches a hang.
    start = time.monotonic()
    while time.monotonic() - start < 120 and client.is_alive():
        with contextlib.suppress(OSError):
            status, body = http("GET", container.url + "/metrics", timeout=10)
            if status == 200 and b"gnpn_solves_admitted 1.0" in body:
                break
        time.sleep(0.05)
    stop_start = time.monotonic()
    docker("stop", "--time", "60", container.name, timeout=90)
    stop_seconds = time.monotonic() - stop_start
    client.join(timeout=60)
    status = answer.get("status")
    ok = status == 200
    report(
        ok,
        "docker stop drains an in-flight request (time_limit_ms 2000) with 200",
        f"status {status} after {answer.get('seconds', 0):.1f} s; "
        f"docker stop took {stop_seconds:.1f} s",
    )
    exit_code = container.state(".State.ExitCode")
    report(
        exit_code == "0" and container.state(".State.OOMKilled") == "false",
        "the container exits with status 0 after docker stop",
        f"exit code {exit_code}",
    )


def check_two_workers(image: str) -> None:
    """--workers 2: prometheus-client's multiprocess files live in the tmpfs /tmp."""
    container = Container(
        image,
        *READ_ONLY,
        command=("gnpn", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "2"),
    )
    try:
        container.wait_ready()
        statuses = [http("POST", container.url + "/allocate", EXAMPLE)[0] for _ in range(6)]
        # Summed over the series of all workers (prometheus-client's multiprocess mode). A
        # request is counted after its last byte went out: a scrape right after may be early
        # (polled until counted; the bound only catches a count that never comes).
        start = time.monotonic()
        while True:
            status, body = http("GET", container.url + "/metrics")
            pattern = r'gnpn_http_requests_total\{([^}]*route="/allocate"[^}]*)\} (\S+)'
            counts = re.findall(pattern, body.decode(errors="replace"))
            served = sum(float(value) for _, value in counts)
            if status != 200 or served >= 6 or time.monotonic() - start > 120:
                break
            time.sleep(0.25)
        listing = container.exec("sh", "-c", "ls /tmp/gnpn-metrics-*/").stdout.split()
        report(
            status == 200
            and statuses == [200] * 6
            and served == 6
            and any(name.endswith(".db") for name in listing),
            "GET /metrics is 200 with --workers 2 under --read-only (multiprocess metrics)",
            f"status {status}; /allocate answered {statuses}, counted {served:g} "
            f"({', '.join(labels for labels, _ in counts)}); "
            f"{len(listing)} files in /tmp/gnpn-metrics-*",
        )
        docker("stop", "--time", "30", container.name, timeout=60)
        exit_code = container.state(".State.ExitCode")
        report(exit_code == "0", "--workers 2 stops with exit status 0", f"exit code {exit_code}")
    finally:
        container.remove()


def _wait_for_job(
    url: str,
    job_id: str,
    wanted: set[str],
    timeout: float = 120,
    *,
    attempts: int = 1,
    searching: bool = False,
) -> dict:
    """The job once its status is in ``wanted``, with at least ``attempts`` runs started and,
    with ``searching``, a first plan in its progress (its search has begun, so a cancel then
    returns that plan): state-based, so a slow machine only waits longer."""
    start, job = time.monotonic(), {}
    while time.monotonic() - start < timeout:
        status, body = http("GET", f"{url}/jobs/{job_id}")
        job = json.loads(body) if status == 200 else {"status": f"HTTP {status}"}
        progress = job.get("progress") or {}
        if (
            job.get("status") in wanted
            and (job.get("attempts") or 0) >= attempts
            and (not searching or progress.get("best_objective") is not None)
        ):
            return job
        time.sleep(0.25)
    return job


def check_jobs_survive_a_restart(image: str) -> None:
    """The job store on a named volume under --read-only: a finished job and a running one
    survive docker kill + docker start (the running one runs again), and a new container on
    the same volume still serves the finished one."""
    volume = f"gnpn-check-{uuid.uuid4().hex[:8]}"
    docker("volume", "create", volume)
    # A lease a loaded machine cannot miss by heartbeats (0.5 s each), short enough that the
    # restarted container claims the killed one's job soon.
    run_args = (*READ_ONLY, "-v", f"{volume}:/var/lib/gnpn", "-e", "GNPN_JOB_LEASE_S=10")
    containers: list[Container] = []
    try:
        container = Container(image, *run_args)
        containers.append(container)
        container.wait_ready()
        short = {**EXAMPLE, "options": {"time_limit_ms": 20000, "max_iterations": 20, "seed": 0}}
        long = {**EXAMPLE, "options": {"time_limit_ms": 600000, "seed": 0}}
        status, body = http("POST", container.url + "/jobs", short)
        short_id = json.loads(body).get("id", "") if status == 202 else ""
        done = _wait_for_job(container.url, short_id, {"succeeded", "failed"})
        status_long, body = http("POST", container.url + "/jobs", long)
        long_id = json.loads(body).get("id", "") if status_long == 202 else ""
        running = _wait_for_job(container.url, long_id, {"running"})
        report(
            status == status_long == 202
            and done.get("status") == "succeeded"
            and running.get("status") == "running",
            "POST /jobs under --read-only with the store on a volume: 202, runs, succeeds",
            f"short job {done.get('status')}, long job {running.get('status')}",
        )
        docker("kill", container.name)
        docker("start", container.name)
        container.wait_ready()
        # the killed container's record still says "running" (attempt 1) until its lease
        # runs out: wait for the second attempt's claim and its first plan before cancelling
        again = _wait_for_job(container.url, long_id, {"running"}, attempts=2, searching=True)
        kept = _wait_for_job(container.url, short_id, {"succeeded"})
        http("DELETE", f"{container.url}/jobs/{long_id}")
        cancelled = _wait_for_job(container.url, long_id, {"cancelled"})
        if isinstance(cancelled.get("result"), dict):
            ok, detail = routes_per_robot(200, json.dumps(cancelled["result"]).encode(), EXAMPLE)
        else:
            ok, detail = False, f"no result (status {cancelled.get('status')})"
        report(
            again.get("attempts") == 2
            and kept.get("result") == done.get("result")
            and cancelled.get("status") == "cancelled"
            and ok,
            "jobs survive docker kill + docker start: the running one runs again, then cancels",
            f"attempts {again.get('attempts')}, finished job kept: "
            f"{kept.get('result') == done.get('result')}; cancelled result: {detail}",
        )
        container.remove()
        replacement = Container(image, *run_args)
        containers.append(replacement)
        replacement.wait_ready()
        status, body = http("GET", f"{replacement.url}/jobs/{short_id}")
        same = status == 200 and json.loads(body).get("result") == done.get("result")
        report(
            same,
            "a new container on the same volume serves the jobs of the old one",
            f"GET /jobs/{{id}}: {status}",
        )
    finally:
        for container in containers:
            container.remove()
        docker("volume", "rm", "-f", volume, check=False)


def _problem(tasks: int, robots: int, seed: int) -> dict:
    import random

    rng = random.Random(seed)
    return {
        "robots": [{"id": f"r{i}", "depot": [50.0, 50.0]} for i in range(robots)],
        "tasks": [
            {"id": f"t{i}", "location": [rng.uniform(0, 100), rng.uniform(0, 100)]}
            for i in range(tasks)
        ],
    }


def measure_memory(image: str, concurrency: int, cpus: str) -> None:
    """Memory of one container (server and LKH worker processes) after realistic calls."""
    container = Container(
        image, *READ_ONLY, "--cpus", cpus, "-e", f"GNPN_SOLVE_CONCURRENCY={concurrency}"
    )
    try:
        container.wait_ready()
        current, peak = container.memory()
        info(f"idle after /readyz: {current:.0f} MiB (peak {peak or 0:.0f} MiB)")
        calls = [
            (100, 5, 0),
            (500, 10, 0),
            (1000, 20, 0),
            (2000, 50, 0),
            (500, 10, 3000),
            (1000, 20, 5000),
            (5000, 100, 0),
        ]
        for tasks, robots, limit in calls:
            problem = _problem(tasks, robots, seed=tasks + robots)
            problem["options"] = {"time_limit_ms": limit, "seed": 0}
            statuses: list[int] = []

            def call(problem: dict = problem, statuses: list[int] = statuses) -> None:
                url = container.url + "/allocate"
                statuses.append(http("POST", url, problem, timeout=300)[0])

            threads = [threading.Thread(target=call) for _ in range(concurrency)]
            start = time.monotonic()
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join()
            seconds = time.monotonic() - start
            current, peak = container.memory()
            processes = container.exec("sh", "-c", "ls -d /proc/[0-9]* | wc -l").stdout.strip()
            info(
                f"{concurrency} x {tasks} tasks / {robots} robots, time_limit_ms {limit}: "
                f"status {sorted(statuses)} in {seconds:.1f} s; now {current:.0f} MiB, "
                f"peak {peak or 0:.0f} MiB, {processes} processes"
            )
        limit = kubernetes_memory_limit_mib()
        if limit is not None and peak is not None:
            report(
                peak < limit,
                "peak memory stays under the Kubernetes memory limit",
                f"peak {peak:.0f} MiB, limit {limit:.0f} MiB",
            )
    finally:
        container.remove()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--image", default="gnpn:latest")
    parser.add_argument("--build", action="store_true", help="run build-image.sh first")
    parser.add_argument(
        "--measure-memory",
        action="store_true",
        help="only measure a container's memory under load (Kubernetes sizing)",
    )
    parser.add_argument("--concurrency", type=int, default=2)
    parser.add_argument("--cpus", default="2")
    args = parser.parse_args()

    if args.build and not check_build():
        print(f"docker-test: {len(passed)} passed, {len(failed)} failed")
        return 1
    size = int(docker("image", "inspect", "--format", "{{.Size}}", args.image))
    info(f"image {args.image}: {size / 1e6:.0f} MB")
    checks = (
        [lambda: measure_memory(args.image, args.concurrency, args.cpus)]
        if args.measure_memory
        else [
            lambda: check_single_worker(args.image),
            lambda: check_two_workers(args.image),
            lambda: check_jobs_survive_a_restart(args.image),
        ]
    )
    for run in checks:
        try:
            run()
        except Exception as error:  # a container that never got ready, docker errors, ...
            report(False, "container checks", f"{type(error).__name__}: {error}")
    print(f"docker-test: {len(passed)} passed, {len(failed)} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
