"""Crash isolation for the native tour solver: run it in child processes.

LKH is C code with global state; on input it does not expect it can segfault or loop, and
in-process that would take the whole service down. ``IsolatedTourSolver`` keeps a small pool
of persistent worker processes, each running its own inner solver (``LKHSolver`` by default):

* one pipe round trip per ``order_many`` call, carrying all tours of one allocation, so the
  overhead is paid once per request, not once per robot;
* thread-safe: a worker is handed out under a lock (an idle-worker queue), so ``workers``
  concurrent requests run in parallel processes and further ones wait their turn;
* when a worker dies (segfault, abort, killed) or exceeds ``timeout_s``, it is killed and a
  fresh one is started at once, and only that call raises ``RoutingError``; the next call is
  served by the replacement;
* an exception raised by the inner solver itself (a Python error, not a crash) comes back as
  ``RoutingError`` and the worker stays alive;
* a worker is recycled (stopped and replaced by a fresh process) after ``max_calls`` calls or
  when its resident memory exceeds ``max_rss_mib``: LKH's native heap grows slowly over
  thousands of calls (~30 -> 40 MiB over ~5,400 requests). The replacement starts at once and
  the next call waits for it only if it arrives before the new process is ready.

Workers use the "spawn" start method by default: the parent may hold threads (a web server, a
torch thread pool), which ``fork`` does not copy safely. ``start_method="forkserver"`` restarts
faster on Linux.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import signal
import threading
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.context import ForkContext, ForkServerContext, SpawnContext
from multiprocessing.process import BaseProcess
from typing import cast

import numpy as np

from ..core.errors import InvalidParameterError, RoutingError
from .coincident import group_coincident
from .lkh import LKHSolver
from .protocol import TourSolver
from .unit_frame import as_tour_arrays

#: How long a fresh worker may take to import numpy and the solver and report ready.
DEFAULT_STARTUP_TIMEOUT_S = 60.0
#: Calls a worker process answers before it is replaced by a fresh one.
DEFAULT_MAX_CALLS = 2000
#: Resident memory above which a worker is replaced after its call.
DEFAULT_MAX_RSS_MIB = 512.0

_PAGE_BYTES = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


# Messages are raw bytes, not pickles: packing all tours into one float array costs a few
# microseconds, pickling one small array per depot and per tour costs ten times more.
# request:  b"t" + int64 count T, int64 sizes[T], float64 points[(sum(sizes) + T) * 2] (depot,
#           stops...) | b"m" + int64 count T, int64 sizes[T], float64 cost blocks (size+1)^2 each
# response: b"o" + int64 orders concatenated | b"e" + utf-8 message | b"r" + solver name
# shutdown: an empty message
_OK, _ERROR, _READY = b"o", b"e", b"r"
_TOURS, _MATRICES = b"t", b"m"


def pack_matrices(blocks: Sequence[np.ndarray]) -> bytes:
    """Cost blocks (node 0 the depot) as one message body; sizes are stop counts."""
    sizes = np.array([len(block) - 1 for block in blocks], dtype=np.int64)
    flat = [np.asarray(block, dtype=np.float64).reshape(-1) for block in blocks]
    values = np.concatenate(flat) if flat else np.zeros(0)
    return np.int64(len(sizes)).tobytes() + sizes.tobytes() + values.tobytes()


def unpack_matrices(message: bytes) -> list[np.ndarray]:
    count = int(np.frombuffer(message, dtype=np.int64, count=1)[0])
    sizes = np.frombuffer(message, dtype=np.int64, count=count, offset=8)
    values = np.frombuffer(message, dtype=np.float64, offset=8 * (1 + count))
    blocks, position = [], 0
    for size in sizes.tolist():
        side = size + 1
        blocks.append(values[position : position + side * side].reshape(side, side))
        position += side * side
    return blocks


def pack_tours(tours: Sequence[tuple[np.ndarray, np.ndarray]]) -> bytes:
    sizes = np.array([len(stops) for _, stops in tours], dtype=np.int64)
    blocks = [
        block
        for depot, stops in tours
        for block in (
            np.asarray(depot, dtype=np.float64).reshape(1, 2),
            np.asarray(stops, dtype=np.float64).reshape(-1, 2),
        )
    ]
    points = np.concatenate(blocks) if blocks else np.zeros((0, 2))
    return np.int64(len(sizes)).tobytes() + sizes.tobytes() + points.tobytes()


def unpack_tours(message: bytes) -> list[tuple[np.ndarray, np.ndarray]]:
    count = int(np.frombuffer(message, dtype=np.int64, count=1)[0])
    sizes = np.frombuffer(message, dtype=np.int64, count=count, offset=8)
    points = np.frombuffer(message, dtype=np.float64, offset=8 * (1 + count)).reshape(-1, 2)
    tours, position = [], 0
    for size in sizes.tolist():
        tours.append((points[position], points[position + 1 : position + 1 + size]))
        position += 1 + size
    return tours


InnerFactory = TourSolver | Callable[[], TourSolver]
WorkerContext = SpawnContext | ForkServerContext | ForkContext


def _worker_context(start_method: str) -> WorkerContext:
    if start_method == "fork":
        return multiprocessing.get_context("fork")
    if start_method == "forkserver":
        return multiprocessing.get_context("forkserver")
    return multiprocessing.get_context("spawn")


def _build_inner(inner: InnerFactory) -> TourSolver:
    """``inner`` is a solver (used as is) or a zero-argument factory of one (a class too)."""
    if not isinstance(inner, type) and hasattr(inner, "order_many"):
        return cast(TourSolver, inner)  # duck-typed: an order_many is all the worker calls
    built: TourSolver = cast(Callable[[], TourSolver], inner)()
    return built


def _worker_main(connection: Connection, inner_factory: InnerFactory) -> None:
    """The child's loop: build the solver once, then answer one message per request."""
    # Ctrl-C in a terminal signals the whole process group: the parent shuts down and closes
    # the pipe, which ends this loop; without this each worker would print a KeyboardInterrupt.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        solver = _build_inner(inner_factory)
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, which raises
        connection.send_bytes(_ERROR + f"the tour solver could not be built: {exc!r}".encode())
        return
    connection.send_bytes(_READY + str(solver.name).encode())
    while True:
        try:
            message = connection.recv_bytes()
        except (EOFError, OSError):
            return  # the parent has gone or closed the pipe
        if not message:
            return  # orderly shutdown
        try:
            kind, body = message[:1], message[1:]
            if kind == _MATRICES:
                orders = solver.order_many_matrices(unpack_matrices(body))
            else:
                orders = solver.order_many(unpack_tours(body))
            flat = np.concatenate(
                [np.asarray(order, dtype=np.int64).reshape(-1) for order in orders]
                or [np.zeros(0, dtype=np.int64)]
            )
            reply = _OK + np.int64(len(orders)).tobytes() + flat.astype(np.int64).tobytes()
        except Exception as exc:  # noqa: BLE001 - any solver failure fails only this request
            reply = _ERROR + f"{type(exc).__name__}: {exc}".encode()
        connection.send_bytes(reply)


class _Worker:
    """One child process and the parent's end of its pipe."""

    def __init__(self, context: WorkerContext, inner_factory: InnerFactory) -> None:
        self._context = context
        self._inner_factory = inner_factory
        self.process: BaseProcess | None = None
        self.connection: Connection | None = None
        self.ready = False
        self.retired = False  # set by the pool's close(): never start again
        self.calls = 0  # answered by the current process
        self.start()

    def start(self) -> None:
        """Start the child without waiting for it (its imports overlap with the caller's work)."""
        parent_end, child_end = self._context.Pipe(duplex=True)
        process = self._context.Process(
            target=_worker_main,
            args=(child_end, self._inner_factory),
            name="gnpn-tour-solver",
            daemon=True,  # never outlives the service
        )
        process.start()
        child_end.close()  # only the child holds it now, so its death gives us EOF
        self.process, self.connection, self.ready = process, parent_end, False
        self.calls = 0

    def rss_mib(self) -> float | None:
        """Resident memory of the child (Linux /proc), None where unknown."""
        if self.process is None or self.process.pid is None:
            return None
        try:
            with open(f"/proc/{self.process.pid}/statm") as handle:
                pages = int(handle.read().split()[1])
        except (OSError, ValueError, IndexError):
            return None
        return pages * _PAGE_BYTES / (1024 * 1024)

    def recycle(self) -> None:
        """An orderly stop, then a fresh process (started, not waited for)."""
        self.stop(kill=False)
        if not self.retired:
            self.start()

    def stop(self, *, kill: bool) -> None:
        process, connection = self.process, self.connection
        if process is None or connection is None:
            return
        if not kill and process.is_alive():
            try:
                connection.send_bytes(b"")
                process.join(timeout=1.0)
            except (OSError, ValueError):
                pass
        if process.is_alive():
            process.kill()
        process.join(timeout=5.0)
        connection.close()
        self.process, self.connection = None, None

    def restart(self) -> None:
        self.stop(kill=True)
        if not self.retired:
            self.start()

    def describe_exit(self) -> str:
        code = self.process.exitcode if self.process is not None else None
        if code is None:
            return "its pipe closed"
        if code < 0:
            return f"it was killed by signal {-code}"
        return f"it exited with status {code}"

    def _live_connection(self) -> Connection:
        if self.connection is None:
            raise RoutingError("the isolated tour solver is closed")
        return self.connection

    def wait_ready(self, timeout_s: float) -> None:
        if self.ready:
            return
        if not self._live_connection().poll(timeout_s):
            self.restart()
            raise RoutingError(f"the tour solver process did not start within {timeout_s:g} s")
        try:
            reply = self._live_connection().recv_bytes()
        except (EOFError, OSError):
            reason = self.describe_exit()
            reply = _ERROR + f"the tour solver process died at start-up ({reason})".encode()
        if reply[:1] != _READY:
            self.restart()
            raise RoutingError(reply[1:].decode(errors="replace"))
        self.ready = True

    def request(self, message: bytes, sizes: list[int], timeout_s: float) -> list[np.ndarray]:
        connection = self._live_connection()
        try:
            connection.send_bytes(message)
        except (OSError, ValueError) as exc:
            self.restart()
            raise _WorkerGone(str(exc)) from exc
        try:
            answered = connection.poll(timeout_s)
        except (OSError, ValueError) as exc:  # closed under us by close()
            raise RoutingError("the isolated tour solver was closed during the call") from exc
        if not answered:
            self.restart()
            raise RoutingError(
                f"the tour solver exceeded its {timeout_s:g} s time limit; it was restarted"
            )
        try:
            reply = connection.recv_bytes()
        except (EOFError, OSError) as exc:
            reason = self.describe_exit() if self._exited() else "its pipe broke"
            self.restart()
            raise RoutingError(f"the tour solver crashed ({reason}); it was restarted") from exc
        if reply[:1] != _OK:
            raise RoutingError(f"the tour solver failed: {reply[1:].decode(errors='replace')}")
        count = int(np.frombuffer(reply, dtype=np.int64, count=1, offset=1)[0])
        flat = np.frombuffer(reply, dtype=np.int64, offset=9).copy()  # writable, owned
        if count != len(sizes) or len(flat) != sum(sizes):
            raise RoutingError(f"the tour solver returned {count} tours for {len(sizes)}")
        return np.split(flat, np.cumsum(sizes)[:-1]) if sizes else []

    def _exited(self) -> bool:
        if self.process is None:
            return True
        self.process.join(timeout=1.0)  # a pipe at EOF means the child is exiting
        return self.process.exitcode is not None


class _WorkerGone(Exception):
    """The request never reached the worker (it had died while idle): safe to retry."""


def _stop_all(workers: list[_Worker]) -> None:
    for worker in workers:
        worker.retired = True
        worker.stop(kill=False)


@dataclass(frozen=True)
class _DefaultFactory:
    """Picklable default: the tuned ``LKHSolver``."""

    name = "lkh"

    def __call__(self) -> TourSolver:
        return LKHSolver()


class IsolatedTourSolver:
    """A ``TourSolver`` whose inner solver runs in ``workers`` persistent child processes.

    ``inner_factory`` is either a picklable solver (``LKHSolver(max_trials=20)``, sent to each
    child as is) or a picklable zero-argument callable that builds one in the child (a class
    such as ``LKHSolver``, or a ``functools.partial``); default: ``LKHSolver()``. ``timeout_s``
    bounds one ``order_many`` call (all tours of one allocation). The program's main module
    must be import-safe (``if __name__ == "__main__":``), as for any "spawn" child.
    """

    def __init__(
        self,
        inner_factory: TourSolver | Callable[[], TourSolver] | None = None,
        timeout_s: float = 10.0,
        *,
        workers: int = 1,
        start_method: str = "spawn",
        startup_timeout_s: float = DEFAULT_STARTUP_TIMEOUT_S,
        name: str | None = None,
        max_calls: int | None = DEFAULT_MAX_CALLS,
        max_rss_mib: float | None = DEFAULT_MAX_RSS_MIB,
    ) -> None:
        if not (isinstance(timeout_s, (int, float)) and timeout_s > 0):
            raise InvalidParameterError(f"timeout_s must be positive, got {timeout_s!r}")
        if not (isinstance(workers, int) and workers >= 1):
            raise InvalidParameterError(f"workers must be a positive int, got {workers!r}")
        if start_method not in multiprocessing.get_all_start_methods():
            raise InvalidParameterError(f"start method {start_method!r} is not available")
        if max_calls is not None and not (isinstance(max_calls, int) and max_calls >= 1):
            raise InvalidParameterError(f"max_calls must be a positive int, got {max_calls!r}")
        if max_rss_mib is not None and not max_rss_mib > 0:
            raise InvalidParameterError(f"max_rss_mib must be positive, got {max_rss_mib!r}")
        self.max_calls = max_calls
        self.max_rss_mib = max_rss_mib
        self.recycled = 0  # workers replaced for their call count or memory
        self.inner_factory = inner_factory or _DefaultFactory()
        self.timeout_s = float(timeout_s)
        self.startup_timeout_s = float(startup_timeout_s)
        self.name = name or f"isolated-{getattr(self.inner_factory, 'name', 'solver')}"
        self._context = _worker_context(start_method)
        self._size = workers
        self._lock = threading.Lock()  # guards the creation of workers
        self._workers: list[_Worker] = []
        self._idle: queue.LifoQueue[_Worker] = queue.LifoQueue()  # LIFO keeps one worker hot
        self._closed = False
        # Children are daemons and die with the parent anyway; this stops them cleanly.
        self._finalizer = weakref.finalize(self, _stop_all, self._workers)

    # -- pool ------------------------------------------------------------------------------

    def _acquire(self) -> _Worker:
        if self._closed:
            raise RoutingError("the isolated tour solver is closed")
        try:
            return self._idle.get_nowait()
        except queue.Empty:
            pass
        with self._lock:
            if self._closed:
                raise RoutingError("the isolated tour solver is closed")
            if len(self._workers) < self._size:
                worker = _Worker(self._context, self.inner_factory)
                self._workers.append(worker)
                return worker
        return self._idle.get()  # all workers busy: wait for one

    def _release(self, worker: _Worker) -> None:
        self._idle.put(worker)

    def warm_up(self) -> None:
        """Start every worker and wait until each has built its solver (for readiness checks)."""
        taken = [self._acquire() for _ in range(self._size)]
        try:
            for worker in taken:
                worker.wait_ready(self.startup_timeout_s)
        finally:
            for worker in taken:
                self._release(worker)

    def close(self) -> None:
        """Stop the workers; later calls raise ``RoutingError``. Idempotent."""
        with self._lock:
            self._closed = True
        self._finalizer()  # runs _stop_all once, however often close() is called

    def __enter__(self) -> IsolatedTourSolver:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    @property
    def worker_pids(self) -> list[int]:
        """Process ids of the live workers (for tests and diagnostics)."""
        return [w.process.pid for w in self._workers if w.process is not None and w.process.pid]

    # -- TourSolver protocol ---------------------------------------------------------------

    def order_many(self, tours: Sequence[tuple[np.ndarray, np.ndarray]]) -> list[np.ndarray]:
        # Coincident stops travel (and are ordered) once: see routing.coincident.
        arrays = [as_tour_arrays(depot, stops) for depot, stops in tours]
        groups = [group_coincident(stops) for _, stops in arrays]
        distinct = [
            (depot, stops if group is None else stops[group.representatives])
            for (depot, stops), group in zip(arrays, groups, strict=True)
        ]
        orders = self._order_many(distinct)
        return [
            order if group is None else group.expand(order)
            for order, group in zip(orders, groups, strict=True)
        ]

    def order_many_matrices(self, blocks: Sequence[np.ndarray]) -> list[np.ndarray]:
        sizes = [len(block) - 1 for block in blocks]
        return self._request(_MATRICES + pack_matrices(blocks), sizes)

    def _order_many(self, tours: Sequence[tuple[np.ndarray, np.ndarray]]) -> list[np.ndarray]:
        return self._request(_TOURS + pack_tours(tours), [len(stops) for _, stops in tours])

    def _request(self, message: bytes, sizes: list[int]) -> list[np.ndarray]:
        worker = self._acquire()
        try:
            worker.wait_ready(self.startup_timeout_s)
            started = time.perf_counter()
            try:
                orders = worker.request(message, sizes, self.timeout_s)
            except _WorkerGone:
                # It died while idle, before seeing this request: one retry on its replacement.
                worker.wait_ready(self.startup_timeout_s)
                remaining = max(self.timeout_s - (time.perf_counter() - started), 1e-3)
                try:
                    orders = worker.request(message, sizes, remaining)
                except _WorkerGone as exc:
                    raise RoutingError(f"the tour solver process is unavailable: {exc}") from exc
            worker.calls += 1
            if self._worn_out(worker):
                self.recycled += 1
                worker.recycle()
        finally:
            self._release(worker)
        return orders

    def _worn_out(self, worker: _Worker) -> bool:
        if self.max_calls is not None and worker.calls >= self.max_calls:
            return True
        if self.max_rss_mib is None:
            return False
        rss = worker.rss_mib()
        return rss is not None and rss > self.max_rss_mib

    def order(self, depot: np.ndarray, stops: np.ndarray) -> np.ndarray:
        return self.order_many([(depot, stops)])[0]
