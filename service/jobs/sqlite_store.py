"""The SQLite job store: the standard library's ``sqlite3``, one file in WAL mode.

One connection per store, used under a lock (a job service makes a few small transactions a
second). Writes start with ``BEGIN IMMEDIATE``, which takes the file's write lock at once: a
claim's read and update are one atomic step even across processes sharing the file. Every
commit is synced (``synchronous=FULL``): a job answered with 202 survives a power cut.
"""

from __future__ import annotations

import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .model import StoreUnavailableError
from .store import Cursor, SqlJobStore, first_schema

#: Each entry moves the schema one version up; applied in order at start-up.
MIGRATIONS = (first_schema("REAL"),)

#: How long a write waits for another process's write lock before the store is "unavailable".
BUSY_TIMEOUT_MS = 10_000


class SqliteJobStore(SqlJobStore):
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._lock = threading.Lock()
        self._connection: sqlite3.Connection | None = None

    def _connect(self) -> sqlite3.Connection:
        if self._connection is None:
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                connection = sqlite3.connect(
                    self.path, isolation_level=None, check_same_thread=False, timeout=10
                )
                connection.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
                connection.execute("PRAGMA journal_mode = WAL")
                connection.execute("PRAGMA synchronous = FULL")
            except (OSError, sqlite3.Error) as exc:
                raise StoreUnavailableError(f"cannot open {self.path}: {exc}") from exc
            self._connection = connection
        return self._connection

    @contextmanager
    def _transaction(self, write: bool) -> Iterator[Cursor]:
        with self._lock:
            connection = self._connect()
            try:
                connection.execute("BEGIN IMMEDIATE" if write else "BEGIN")
            except sqlite3.Error as exc:
                raise StoreUnavailableError(f"{self.path}: {exc}") from exc
            cursor = connection.cursor()
            try:
                yield cursor
            except BaseException as exc:
                connection.rollback()
                if isinstance(exc, sqlite3.Error):
                    raise StoreUnavailableError(f"{self.path}: {exc}") from exc
                raise
            else:
                try:
                    connection.commit()
                except sqlite3.Error as exc:
                    connection.rollback()
                    raise StoreUnavailableError(f"{self.path}: {exc}") from exc

    def migrate(self) -> None:
        with self._transaction(write=True) as cursor:
            cursor.execute("CREATE TABLE IF NOT EXISTS gnpn_schema_version (version INTEGER)")
            cursor.execute("SELECT MAX(version) FROM gnpn_schema_version")
            current = cursor.fetchone()[0] or 0
            for version, script in enumerate(MIGRATIONS[current:], start=current + 1):
                for statement in filter(str.strip, script.split(";")):
                    cursor.execute(statement)
                cursor.execute("INSERT INTO gnpn_schema_version (version) VALUES (?)", (version,))

    def ping(self) -> None:
        with self._transaction(write=False) as cursor:
            cursor.execute("SELECT COUNT(*) FROM gnpn_schema_version")
            cursor.fetchone()

    def close(self) -> None:
        with self._lock:
            if self._connection is not None:
                self._connection.close()
                self._connection = None
