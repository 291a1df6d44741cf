"""The PostgreSQL job store (psycopg 3), for several replicas sharing one queue.

A claim is ``SELECT ... FOR UPDATE SKIP LOCKED`` inside the claiming transaction: two replicas
claiming at once lock different rows, and neither waits for the other. Submissions take a
transaction-scoped advisory lock, so the queue bound and the idempotency check see every
committed submission. Connections come from a small pool of this store's own; one that failed
is dropped, so a restarted server is reconnected to on the next operation.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import psycopg

from .model import StoreUnavailableError
from .store import Cursor, SqlJobStore, first_schema

MIGRATIONS = (first_schema("DOUBLE PRECISION"),)

#: Advisory lock keys (any two constants no other application of the database uses).
_MIGRATION_LOCK = 0x676E706E01
_SUBMISSION_LOCK = 0x676E706E02
#: Connections kept open; more concurrent operations wait for one.
POOL_SIZE = 4
CONNECT_TIMEOUT_S = 5
#: A statement that runs longer than this fails (the store counts as unavailable).
STATEMENT_TIMEOUT_MS = 10_000


class PostgresJobStore(SqlJobStore):
    placeholder = "%s"
    claim_lock = "FOR UPDATE SKIP LOCKED"

    def __init__(self, url: str, pool_size: int = POOL_SIZE) -> None:
        self.url = url
        self._idle: queue.LifoQueue[psycopg.Connection[Any]] = queue.LifoQueue()
        self._slots = threading.BoundedSemaphore(pool_size)

    def _connect(self) -> psycopg.Connection[Any]:
        try:
            return psycopg.connect(
                self.url,
                autocommit=True,  # each operation is one explicit transaction() block
                connect_timeout=CONNECT_TIMEOUT_S,
                options=f"-c statement_timeout={STATEMENT_TIMEOUT_MS}",
            )
        except psycopg.Error as exc:
            raise StoreUnavailableError(f"cannot connect to PostgreSQL: {exc}") from exc

    @contextmanager
    def _transaction(self, write: bool) -> Iterator[Cursor]:
        with self._slots:
            try:
                connection = self._idle.get_nowait()
            except queue.Empty:
                connection = self._connect()
            healthy = False
            try:
                with connection.transaction(), connection.cursor() as cursor:
                    yield cursor
                healthy = True
            except psycopg.Error as exc:
                raise StoreUnavailableError(f"PostgreSQL: {exc}") from exc
            finally:
                if healthy or (not connection.closed and not connection.broken):
                    self._idle.put(connection)
                else:
                    connection.close()

    def _lock_submissions(self, cursor: Cursor) -> None:
        cursor.execute("SELECT pg_advisory_xact_lock(%s)", (_SUBMISSION_LOCK,))

    def migrate(self) -> None:
        with self._transaction(write=True) as cursor:
            # Replicas starting together: one migrates, the others wait and find it done.
            cursor.execute("SELECT pg_advisory_xact_lock(%s)", (_MIGRATION_LOCK,))
            cursor.execute("CREATE TABLE IF NOT EXISTS gnpn_schema_version (version INTEGER)")
            cursor.execute("SELECT MAX(version) FROM gnpn_schema_version")
            current = cursor.fetchone()[0] or 0
            for version, script in enumerate(MIGRATIONS[current:], start=current + 1):
                for statement in filter(str.strip, script.split(";")):
                    cursor.execute(statement)
                cursor.execute("INSERT INTO gnpn_schema_version (version) VALUES (%s)", (version,))

    def ping(self) -> None:
        with self._transaction(write=False) as cursor:
            cursor.execute("SELECT COUNT(*) FROM gnpn_schema_version")
            cursor.fetchone()

    def close(self) -> None:
        while True:
            try:
                self._idle.get_nowait().close()
            except queue.Empty:
                return
