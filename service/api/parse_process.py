"""Large /allocate bodies parsed in child processes, so their parse never holds our GIL.

pydantic parses and validates JSON in Rust without releasing the GIL: ~0.5 s for a
2,000-location matrix (30 MB of JSON), during which a worker thread blocks the event loop as
surely as the loop itself would (``/healthz`` p99 ~0.5 s while two clients post such bodies).
Here a child process does the whole parse (the same ``parse_allocate_request``, so the same
answers and errors) and decodes the matrices into float64 arrays; what comes back is the
request with its robots and tasks, and the arrays instead of millions of Python floats, which
unpickle as one copy each.

For /allocate the child goes on to the ``core.Problem`` (``mapping.to_problem``: the numpy
checks of every entry and, for a matrix-only request, the MDS embedding, ~1.2 s at 2,000
locations, much of it holding the GIL) and sends it back with the request, or the 422
``to_problem`` raised: the server then only unpickles arrays, sent out of band (pickle
protocol 5) so that their bytes are read straight into place off the GIL, and kept read-only as
the core made them. It does so only for a request within the server's limits (sent along),
so an oversized one costs no embedding, and the server still checks the limits first: every
answer is the one of the in-process path, in the same order.

The protocol on the child's stdin and a duplicate of its stdout is length-prefixed frames: per
body, the pickled limits (an empty frame: parse only) and the raw body in; out, the pickled
request, ``PreparedRequest`` or ``ApiError``, then its out-of-band buffers. The child is a
plain ``python -m`` of this module (not ``multiprocessing``, whose spawn would re-import the
server's main module and with it the solver and torch), starts on the first large body, and
exits when its stdin closes.
"""

from __future__ import annotations

import ctypes
import logging
import os
import pickle
import queue
import signal
import struct
import subprocess
import sys
import threading
from collections.abc import Callable
from typing import IO

from .errors import ApiError
from .mapping import Limits, check_limits, to_problem
from .matrices import decode_matrices
from .request_body import PreparedRequest, parse_allocate_request
from .schemas import AllocateRequest

logger = logging.getLogger("gnpn.api")

_LENGTH = struct.Struct("<Q")


class ParseProcessError(RuntimeError):
    """The parse process died or answered nonsense (it is replaced on the next body)."""


def _read_frame(stream: IO[bytes]) -> bytes | None:
    """One frame, or None at the end of the stream."""
    head = stream.read(_LENGTH.size)
    if len(head) < _LENGTH.size:
        return None
    (size,) = _LENGTH.unpack(head)
    data = stream.read(size)
    if len(data) < size:
        return None
    return data


def _write_frame(stream: IO[bytes], data: bytes | memoryview) -> None:
    stream.write(_LENGTH.pack(len(data)))
    stream.write(data)
    stream.flush()


def _write_answer(stream: IO[bytes], answer: object) -> None:
    """``answer`` pickled with its large arrays out of band: the pickle, the number of buffers,
    then each buffer's read-only flag and bytes."""
    buffers: list[pickle.PickleBuffer] = []
    _write_frame(stream, pickle.dumps(answer, protocol=5, buffer_callback=buffers.append))
    _write_frame(stream, _LENGTH.pack(len(buffers)))
    for buffer in buffers:
        view = buffer.raw()
        _write_frame(stream, b"r" if view.readonly else b"w")
        _write_frame(stream, view)


def _read_buffer(stream: IO[bytes]) -> bytearray | None:
    """One frame read into a fresh buffer: the copy happens in ``readinto``, which releases the
    GIL, instead of in ``pickle.loads``, which holds it (~25 ms for a 2,000-location matrix)."""
    head = stream.read(_LENGTH.size)
    if len(head) < _LENGTH.size:
        return None
    (size,) = _LENGTH.unpack(head)
    data = bytearray(size)
    view = memoryview(data)
    done = 0
    while done < size:
        got = stream.readinto(view[done:])  # type: ignore[attr-defined]
        if not got:
            return None
        done += got
    return data


def _read_answer(stream: IO[bytes]) -> object:
    """What ``_write_answer`` wrote; the arrays keep their read-only flag."""
    answer = _read_frame(stream)
    count = _read_frame(stream)
    if answer is None or count is None:
        raise ParseProcessError("the parse process exited")
    buffers: list[bytearray | memoryview] = []
    for _ in range(_LENGTH.unpack(count)[0]):
        flag = _read_frame(stream)
        data = _read_buffer(stream)
        if flag is None or data is None:
            raise ParseProcessError("the parse process exited")
        buffers.append(memoryview(data).toreadonly() if flag == b"r" else data)
    return pickle.loads(answer, buffers=buffers)  # noqa: S301 - our own child, private pipe


def parse_and_decode(raw: bytes) -> AllocateRequest | ApiError:
    """The child's work on one body: the validated request with its matrices decoded, or the
    error to answer with."""
    try:
        request = parse_allocate_request(raw)
        if request.matrices is not None:
            decode_matrices(request.matrices)
        return request
    except ApiError as exc:
        return exc


def parse_and_prepare(raw: bytes, limits: Limits) -> PreparedRequest | ApiError:
    """The child's work on one /allocate body: ``parse_and_decode``, then, for a request within
    ``limits``, its ``Problem`` or the ``ApiError`` that ``to_problem`` raised. Anything else
    (over a limit, an unexpected failure) comes back without a problem, for the server to meet
    on its own path and answer as it always did."""
    parsed = parse_and_decode(raw)
    if isinstance(parsed, ApiError):
        return parsed
    try:
        check_limits(parsed, limits)
    except ApiError:
        return PreparedRequest(parsed)
    # to_problem clears the request's matrices once it succeeds: the server gets them only in
    # the problem. Where it fails half-way, the request goes back as the server would keep it.
    try:
        return PreparedRequest(parsed, problem=to_problem(parsed))
    except ApiError as exc:
        return PreparedRequest(parsed, problem_error=exc)
    except Exception:  # noqa: BLE001 - the server's own to_problem meets it and answers
        logger.exception("to_problem failed in the parse process; the server retries it")
        return PreparedRequest(parse_allocate_request(raw))


class _Child:
    """One parse process."""

    def __init__(self) -> None:
        # The parent's import path, so the child finds this package however the server started.
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        self.process = subprocess.Popen(
            [sys.executable, "-m", __name__],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
        )

    def run(self, raw: bytes, limits: Limits | None) -> object:
        """The child's answer on ``raw`` (an ``ApiError`` raised)."""
        assert self.process.stdin is not None and self.process.stdout is not None
        try:
            _write_frame(self.process.stdin, b"" if limits is None else pickle.dumps(limits))
            _write_frame(self.process.stdin, raw)
        except OSError as exc:
            raise ParseProcessError(f"the parse process is gone ({exc})") from exc
        try:
            result = _read_answer(self.process.stdout)
        except ParseProcessError as exc:
            raise ParseProcessError(f"{exc} ({self.process.poll()})") from exc
        if isinstance(result, ApiError):
            raise result
        return result

    def close(self) -> None:
        if self.process.stdin is not None:
            try:
                self.process.stdin.close()  # the child exits at the end of its input
            except OSError:  # it is gone already, with a frame unsent
                pass
        try:
            self.process.wait(5)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        if self.process.stdout is not None:
            self.process.stdout.close()


class ParseProcesses:
    """Up to ``processes`` parse processes, started when first needed; a body waits for a free
    one. ``parse`` and ``prepare`` block (pipe I/O, which releases the GIL): call them from a
    worker thread. A process that dies costs its body a 500 ``parse_failed`` and is replaced
    for the next."""

    def __init__(self, processes: int) -> None:
        if processes < 1:
            raise ValueError(f"processes must be >= 1, got {processes}")
        self.processes = processes
        self._idle: queue.SimpleQueue[_Child | None] = queue.SimpleQueue()
        for _ in range(processes):
            self._idle.put(None)  # a slot whose process is not started yet
        self._lock = threading.Lock()
        self._children: set[_Child] = set()
        self._closed = False

    def parse(self, raw: bytes) -> AllocateRequest:
        """The validated request, its matrices decoded."""
        result = self._run(raw, None)
        if not isinstance(result, AllocateRequest):
            raise self._nonsense(result)
        return result

    def prepare(self, raw: bytes, limits: Limits) -> PreparedRequest:
        """The validated request and, within ``limits``, its problem or its 422."""
        result = self._run(raw, limits)
        if not isinstance(result, PreparedRequest):
            raise self._nonsense(result)
        return result

    def _nonsense(self, result: object) -> ApiError:
        logger.error("the parse process answered a %s", type(result).__name__)
        return ApiError(500, "parse_failed", "the process parsing this body answered nonsense")

    def _run(self, raw: bytes, limits: Limits | None) -> object:
        child = self._idle.get()
        try:
            if child is None:
                child = self._start()
            return child.run(raw, limits)
        except ParseProcessError as exc:
            logger.error("body parse process failed (%s); it is replaced for the next body", exc)
            if child is not None:
                self._forget(child)
                child = None
            raise ApiError(
                500,
                "parse_failed",
                "the process parsing this body failed; it is replaced for the next request",
            ) from exc
        finally:
            self._idle.put(child)

    def _start(self) -> _Child:
        with self._lock:
            if self._closed:
                raise ParseProcessError("the server is shutting down")
            child = _Child()
            self._children.add(child)
            return child

    def _forget(self, child: _Child) -> None:
        with self._lock:
            self._children.discard(child)
        child.close()

    def close(self) -> None:
        with self._lock:
            self._closed = True
            children = list(self._children)
            self._children.clear()
        for child in children:
            child.close()


def _memory_releaser() -> Callable[[int], object] | None:
    """glibc's ``malloc_trim(0)``, where there is one: after a body of JSON rows the freed
    Python floats (~250 MB for 2,000 locations) would otherwise stay in this process's RSS."""
    try:
        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):  # not glibc
        return None


def _serve() -> None:
    """The child: frames in on stdin, answers out on what was stdout (stdout itself now goes
    to stderr, so a stray print cannot corrupt a frame)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the server, which closes stdin
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    requests = sys.stdin.buffer
    release = _memory_releaser()
    while (head := _read_frame(requests)) is not None:
        raw = _read_frame(requests)
        if raw is None:
            break
        limits: Limits | None = pickle.loads(head) if head else None  # noqa: S301 - our server
        answer = parse_and_decode(raw) if limits is None else parse_and_prepare(raw, limits)
        _write_answer(answers, answer)
        del raw, answer
        if release is not None:
            release(0)


if __name__ == "__main__":
    _serve()
