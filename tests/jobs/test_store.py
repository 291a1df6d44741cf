"""The job stores (real SQLite file, real PostgreSQL): each state change, leases, crashes."""

from __future__ import annotations

import json
import threading
import time

import pytest

from service.jobs import JobStatus, NewJob, Progress, StoreUnavailableError, open_store
from service.jobs.model import IdempotencyConflictError, QueueFullError

TTL = 100.0


def submit(store, body="{}", key=None, now=None, max_queued=100):
    job, created = store.submit(NewJob(body, "hash-" + body, key), now or time.time(), max_queued)
    return job


def test_a_job_goes_from_queued_to_succeeded_with_its_result(store):
    """submit -> claim (running, attempt 1) -> heartbeat (progress) -> finish (result, TTL)."""
    # one clock reading for every step: the lease holds however slowly the steps run
    now = time.time()
    job = submit(store, '{"a": 1}', now=now)
    assert job.status is JobStatus.QUEUED and job.attempts == 0 and len(job.id) >= 24
    claimed = store.claim("me", now, 10, 2, TTL)
    assert claimed.id == job.id and claimed.status is JobStatus.RUNNING and claimed.attempts == 1
    assert claimed.request == '{"a": 1}'
    assert store.claim("other", now, 10, 2, TTL) is None  # nothing else to run
    beat = store.heartbeat(job.id, "me", now, 10, Progress(5.0, 2.0, 1.5, 3))
    assert beat.still_owned and not beat.cancel_requested
    assert store.get(job.id).progress == Progress(5.0, 2.0, 1.5, 3)
    assert store.finish(job.id, "me", JobStatus.SUCCEEDED, now, TTL, Progress(9.0), "{}", None)
    done = store.get(job.id)
    assert done.status is JobStatus.SUCCEEDED and done.result == "{}" and done.owner is None
    assert done.expires_at == pytest.approx(now + TTL)
    counts = store.counts()
    assert counts[JobStatus.SUCCEEDED] == 1 and counts[JobStatus.QUEUED] == 0


def test_ids_are_random_and_unknown_ids_are_none(store):
    """Ids share no prefix pattern a client could count up; an unknown id is not found."""
    ids = {submit(store, str(k)).id for k in range(20)}
    assert len(ids) == 20
    assert store.get("no-such-job") is None
    assert store.cancel("no-such-job", time.time(), TTL) is None


def test_idempotency_key_returns_the_first_job_or_conflicts(store):
    """The same key and body: the existing job; the same key, another body: a conflict."""
    first, created = store.submit(NewJob("{}", "h1", "key-1"), time.time(), 10)
    again, created_again = store.submit(NewJob("{}", "h1", "key-1"), time.time(), 10)
    assert created and not created_again and again.id == first.id
    with pytest.raises(IdempotencyConflictError):
        store.submit(NewJob("{}", "h2", "key-1"), time.time(), 10)
    assert store.counts()[JobStatus.QUEUED] == 1


def test_the_queue_is_bounded(store):
    """At max_queued queued jobs a submission is refused and nothing is stored."""
    for k in range(3):
        submit(store, str(k), max_queued=3)
    with pytest.raises(QueueFullError):
        submit(store, "4", max_queued=3)
    assert store.counts()[JobStatus.QUEUED] == 3


def test_cancel_a_queued_job_at_once_and_a_running_one_through_its_heartbeat(store):
    """Queued: cancelled now, never claimed. Running: the runner's heartbeat sees the request.
    Cancelling again changes nothing."""
    now = time.time()  # one clock reading: the lease holds however slowly the steps run
    queued = submit(store, "q", now=now)
    running = submit(store, "r", now=now - 1)  # older: claimed first
    assert store.claim("me", now, 10, 2, TTL).id == running.id
    assert store.cancel(queued.id, now, TTL).status is JobStatus.CANCELLED
    assert store.claim("me", now, 10, 2, TTL) is None
    asked = store.cancel(running.id, now, TTL)
    assert asked.status is JobStatus.RUNNING and asked.cancel_requested
    assert store.heartbeat(running.id, "me", now, 10, Progress()).cancel_requested
    store.finish(running.id, "me", JobStatus.CANCELLED, now, TTL, Progress(), "{}", None)
    again = store.cancel(running.id, now, TTL)
    assert again.status is JobStatus.CANCELLED and again.result == "{}"


def test_an_expired_lease_is_claimed_again_and_a_second_crash_fails_the_job(store):
    """A runner that stops renewing loses the job to another (attempt 2, the first runner's
    heartbeat and finish are refused); after max_attempts crashes it fails with job_crashed."""
    job = submit(store)
    now = time.time()
    store.claim("a", now, 5, 2, TTL)
    assert store.claim("b", now + 1, 5, 2, TTL) is None  # the lease still holds
    second = store.claim("b", now + 6, 5, 2, TTL)
    assert second.id == job.id and second.attempts == 2 and second.owner == "b"
    assert not store.heartbeat(job.id, "a", now + 6, 5, Progress()).still_owned
    assert not store.finish(job.id, "a", JobStatus.SUCCEEDED, now + 6, TTL, Progress(), "{}", None)
    assert store.claim("c", now + 12, 5, 2, TTL) is None  # crashed twice: not run again
    failed = store.get(job.id)
    assert failed.status is JobStatus.FAILED and failed.attempts == 2
    assert json.loads(failed.error)["code"] == "job_crashed"


def test_a_released_job_is_queued_again_without_counting_the_attempt(store):
    """A graceful stop puts the job back; the next claim is attempt 1 again."""
    now = time.time()
    job = submit(store, now=now)
    store.claim("a", now, 5, 2, TTL)
    store.release(job.id, "a")
    assert store.get(job.id).status is JobStatus.QUEUED
    assert store.claim("b", now, 5, 2, TTL).attempts == 1


def test_pages_are_newest_first_filtered_and_without_results(store):
    """limit + cursor walk every job exactly once, newest first; status filters."""
    base = time.time()
    ids = [submit(store, str(k), now=base + k).id for k in range(5)]
    store.claim("me", base + 10, 5, 2, TTL)  # the oldest runs
    seen, cursor = [], None
    while True:
        page, cursor = store.list(None, 2, cursor)
        assert all(job.request is None and job.result is None for job in page)
        seen += [job.id for job in page]
        if cursor is None:
            break
    assert seen == ids[::-1]
    running, _ = store.list(JobStatus.RUNNING, 10, None)
    assert [job.id for job in running] == [ids[0]]
    with pytest.raises(ValueError):
        store.list(None, 2, "not-a-cursor")


def test_expired_jobs_lose_their_bodies_and_then_their_tombstones(store):
    """After the TTL a purge drops request and result (the row says it expired), and after
    the tombstone time the row itself."""
    job = submit(store)
    now = time.time()
    store.claim("me", now, 5, 2, TTL)
    store.finish(job.id, "me", JobStatus.SUCCEEDED, now, 1.0, Progress(), "{}", None)
    assert store.purge(now + 0.5, keep_tombstones_s=10) == 0
    assert store.purge(now + 2, keep_tombstones_s=10) == 1
    expired = store.get(job.id)
    assert expired.expired(now + 2) and expired.request is None and expired.result is None
    store.purge(now + 20, keep_tombstones_s=10)
    assert store.get(job.id) is None


def test_concurrent_claims_take_each_job_exactly_once(store):
    """Eight threads claiming at once (SKIP LOCKED on PostgreSQL, BEGIN IMMEDIATE on SQLite):
    every job is claimed by exactly one of them."""
    now = time.time()
    ids = {submit(store, str(k), now=now).id for k in range(40)}
    claimed: list[str] = []
    lock = threading.Lock()

    def claim_all(owner: str) -> None:
        # one clock reading: no lease runs out however long the threads take
        while (job := store.claim(owner, now, 30, 2, TTL)) is not None:
            with lock:
                claimed.append(job.id)

    threads = [threading.Thread(target=claim_all, args=(f"w{k}",)) for k in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(60)
    assert sorted(claimed) == sorted(ids)


def test_migrations_run_once_and_a_second_start_finds_them(store):
    """migrate() is idempotent: a second replica starting finds the schema and the jobs."""
    job = submit(store)
    store.migrate()
    assert store.get(job.id).id == job.id


def test_an_unreachable_store_raises_store_unavailable(tmp_path):
    """A PostgreSQL that does not answer and a SQLite path that cannot be a file raise
    StoreUnavailableError (the HTTP layer's 503), never another error."""
    dead = open_store("postgresql://postgres@127.0.0.1:1/postgres")
    with pytest.raises(StoreUnavailableError):
        dead.ping()
    (tmp_path / "file").write_text("not a directory")
    blocked = open_store(f"sqlite://{tmp_path / 'file' / 'jobs.sqlite3'}")
    with pytest.raises(StoreUnavailableError):
        blocked.migrate()


def test_postgres_comes_back_after_a_restart(postgres):
    """Operations fail while the server is down (nothing half written) and work again once
    it is back: the pool drops broken connections."""
    store = open_store(postgres.new_database())
    store.migrate()
    job = submit(store)
    postgres.stop()
    try:
        with pytest.raises(StoreUnavailableError):
            submit(store, "during")
    finally:
        postgres.start()
    deadline = time.monotonic() + 120  # only catches a hang
    while True:
        try:
            store.ping()
            break
        except StoreUnavailableError:
            assert time.monotonic() < deadline
            time.sleep(0.2)
    assert store.get(job.id).id == job.id
    assert store.counts()[JobStatus.QUEUED] == 1  # the failed submission left nothing
    store.close()
