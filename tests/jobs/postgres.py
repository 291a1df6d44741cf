"""A throwaway PostgreSQL cluster for the tests: Debian's server binaries, ``initdb`` into a
temporary directory, ``pg_ctl`` on a free loopback port, run as an unprivileged user (the
server refuses root), stopped and deleted at the end of the session. ``make postgres``
installs the binaries on Debian; without them the tests that need a server skip, saying so.
"""

from __future__ import annotations

import contextlib
import glob
import os
import pwd
import secrets
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

#: The unprivileged user the cluster runs as when the tests run as root.
TEST_USER = "gnpn-test"
#: How long ``pg_ctl -w`` waits for the server to start or stop: only catches a hang (its
#: default, 60 s, is a speed verdict on a loaded machine).
PG_CTL_WAIT_S = "600"


def _bin_dir() -> Path | None:
    configured = os.environ.get("GNPN_TEST_PG_BIN")
    candidates = [configured] if configured else []
    candidates += sorted(glob.glob("/usr/lib/postgresql/*/bin"), key=_version, reverse=True)
    found = shutil.which("initdb")
    if found:
        candidates.append(str(Path(found).parent))
    for candidate in candidates:
        if candidate and (Path(candidate) / "initdb").exists():
            return Path(candidate)
    return None


def _version(path: str) -> int:
    try:
        return int(Path(path).parent.name.split(".")[0])
    except ValueError:
        return 0


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _unprivileged_user() -> str | None:
    """None when not root (the cluster runs as us); else a user without privileges."""
    if os.geteuid() != 0:
        return None
    with contextlib.suppress(KeyError):
        pwd.getpwnam(TEST_USER)
        return TEST_USER
    if shutil.which("useradd"):
        created = subprocess.run(
            ["useradd", "--system", "--no-create-home", "--shell", "/usr/sbin/nologin", TEST_USER],
            capture_output=True,
        )
        if created.returncode == 0:
            return TEST_USER
    return "nobody"


@dataclass
class PostgresCluster:
    bin_dir: Path
    directory: Path
    port: int
    user: str | None

    @property
    def data(self) -> Path:
        return self.directory / "data"

    def url(self, database: str = "postgres") -> str:
        return f"postgresql://postgres@127.0.0.1:{self.port}/{database}"

    def _run(self, *args: str) -> None:
        result = subprocess.run(
            [str(self.bin_dir / args[0]), *args[1:]],
            user=self.user,
            capture_output=True,
            text=True,
            cwd=self.directory,
        )
        if result.returncode != 0:
            raise RuntimeError(f"{args[0]} failed: {result.stdout}{result.stderr}")

    def start(self) -> None:
        options = f"-p {self.port} -h 127.0.0.1 -k {self.directory} -F -c fsync=off"
        self._run(
            "pg_ctl", "-D", str(self.data), "-o", options, "-l", "server.log",
            "-w", "-t", PG_CTL_WAIT_S, "start",
        )  # fmt: skip

    def stop(self, mode: str = "fast") -> None:
        self._run("pg_ctl", "-D", str(self.data), "-m", mode, "-w", "-t", PG_CTL_WAIT_S, "stop")

    def new_database(self) -> str:
        """A fresh, empty database's URL (each test gets its own)."""
        import psycopg

        name = "gnpn_" + secrets.token_hex(6)
        with psycopg.connect(self.url(), autocommit=True) as connection:
            connection.execute(f"CREATE DATABASE {name}")
        return self.url(name)


@contextlib.contextmanager
def postgres_cluster() -> Iterator[PostgresCluster]:
    bin_dir = _bin_dir()
    if bin_dir is None:
        pytest.skip(
            "no PostgreSQL server binaries (initdb, pg_ctl): `make postgres` installs Debian's "
            "postgresql package as root; these tests need a real server"
        )
    user = _unprivileged_user()
    directory = Path(tempfile.mkdtemp(prefix="gnpn-pg-"))
    if user is not None:
        os.chown(directory, pwd.getpwnam(user).pw_uid, pwd.getpwnam(user).pw_gid)
    cluster = PostgresCluster(bin_dir, directory, _free_port(), user)
    try:
        cluster._run("initdb", "-D", str(cluster.data), "-U", "postgres", "-A", "trust", "-N")
        cluster.start()
        yield cluster
    finally:
        with contextlib.suppress(Exception):
            cluster.stop("immediate")
        shutil.rmtree(directory, ignore_errors=True)


@pytest.fixture(scope="session")
def postgres() -> Iterator[PostgresCluster]:
    with postgres_cluster() as cluster:
        yield cluster


@pytest.fixture
def postgres_url(postgres: PostgresCluster) -> str:
    return postgres.new_database()
