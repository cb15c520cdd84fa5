"""The SQLite store: WAL on a real file, schema version, idempotency, claims, recovery."""

from __future__ import annotations

import sqlite3

import pytest

from service.jobs.runner import worker_lost_problem
from service.store import IdempotencyConflict, SchemaVersionError, SqliteStore


@pytest.fixture
def store(tmp_path):
    store = SqliteStore(tmp_path / "var" / "jobs.sqlite3")
    yield store
    store.close()


def _tasks(count):
    return [{"index": index} for index in range(count)]


def test_database_is_a_wal_file_with_a_schema_version(store, tmp_path):
    assert (tmp_path / "var" / "jobs.sqlite3").is_file()
    assert store.journal_mode() == "wal"
    assert store.schema_version() == 1


def test_a_newer_schema_is_refused(tmp_path):
    path = tmp_path / "db.sqlite3"
    SqliteStore(path).close()
    with sqlite3.connect(path) as connection:
        connection.execute("UPDATE schema_version SET version = 99")
    with pytest.raises(SchemaVersionError):
        SqliteStore(path)


def test_same_key_and_body_return_the_same_job_and_another_body_conflicts(store):
    job, created = store.create_job(job_id="a", request={}, plan={}, tasks=_tasks(2), idempotency_key="k", body_hash="h1")
    assert created
    again, created_again = store.create_job(job_id="b", request={}, plan={}, tasks=_tasks(2), idempotency_key="k", body_hash="h1")
    assert (again.id, created_again) == ("a", False)
    assert store.find_idempotent_job("k", "h1").id == "a"
    with pytest.raises(IdempotencyConflict):
        store.find_idempotent_job("k", "h2")
    with pytest.raises(IdempotencyConflict):
        store.create_job(job_id="c", request={}, plan={}, tasks=_tasks(1), idempotency_key="k", body_hash="h2")
    assert [j.id for j in store.list_jobs()] == ["a"]


def test_claims_go_oldest_job_first_and_mark_it_running(store):
    store.create_job(job_id="first", request={}, plan={}, tasks=_tasks(2))
    store.create_job(job_id="second", request={}, plan={}, tasks=_tasks(1))
    claims = [store.claim_next_floor() for _ in range(4)]
    assert [(c.job_id, c.index) for c in claims[:3]] == [("first", 0), ("first", 1), ("second", 0)]
    assert claims[3] is None
    job = store.get_job("first")
    assert job.status == "running" and job.attempts == 1 and job.started_at


def test_progress_counts_each_finished_floor_once(store):
    store.create_job(job_id="j", request={}, plan={}, tasks=_tasks(2))
    claim = store.claim_next_floor()
    assert store.finish_floor("j", claim.index, {"ok": 1}).floors_done == 1
    assert store.finish_floor("j", claim.index, {"ok": 1}).floors_done == 1


def test_cancel_of_a_queued_job_is_immediate_and_its_floors_are_never_claimed(store):
    store.create_job(job_id="j", request={}, plan={}, tasks=_tasks(3))
    assert store.request_cancel("j").status == "cancelled"
    assert store.claim_next_floor() is None
    assert [status for status, _ in store.floor_statuses("j")] == ["cancelled"] * 3


def test_cancel_of_a_running_job_withdraws_pending_floors(store):
    store.create_job(job_id="j", request={}, plan={}, tasks=_tasks(3))
    store.claim_next_floor()
    job = store.request_cancel("j")
    assert job.status == "cancelled" and job.finished_at
    assert [status for status, _ in store.floor_statuses("j")] == ["running", "cancelled", "cancelled"]
    assert store.claim_next_floor() is None


def test_recovery_requeues_running_jobs_then_fails_them_as_worker_lost(store):
    store.create_job(job_id="j", request={}, plan={}, tasks=_tasks(1))
    problem = worker_lost_problem("lost")
    for attempt in range(1, 3):
        assert store.claim_next_floor().attempts == attempt
        assert store.recover(max_attempts=3, worker_lost_problem=problem) == (["j"], [])
        assert store.get_job("j").status == "queued"
    store.claim_next_floor()
    assert store.recover(max_attempts=3, worker_lost_problem=problem) == ([], ["j"])
    job = store.get_job("j")
    assert job.status == "failed"
    assert job.error["type"].endswith("worker-lost") and "3 times" in job.error["detail"]


def test_job_list_pages_newest_first_with_status_filter(store):
    for name in "abcde":
        store.create_job(job_id=name, request={}, plan={}, tasks=_tasks(1))
    store.request_cancel("c")
    page = store.list_jobs(limit=2)
    assert [j.id for j in page] == ["e", "d"]
    assert [j.id for j in store.list_jobs(limit=10, before_seq=page[-1].seq)] == ["c", "b", "a"]
    assert [j.id for j in store.list_jobs(status="cancelled")] == ["c"]


def test_buildings_round_trip(store):
    record, created = store.put_building("b1", {"name": "x", "floors": []}, "hash1")
    assert created
    _record, created_again = store.put_building("b1", {"name": "y", "floors": []}, "hash2")
    assert not created_again
    assert store.get_building("b1").body["name"] == "y"
    assert store.get_building("b1").created_at == record.created_at
    assert [b.id for b in store.list_buildings(limit=10)] == ["b1"]
    assert store.delete_building("b1") and not store.delete_building("b1")


def test_a_clean_shutdown_requeues_running_jobs_without_counting_the_start(store):
    store.create_job(job_id="j", request={}, plan={}, tasks=_tasks(2))
    store.claim_next_floor()
    assert store.release_running() == ["j"]
    job = store.get_job("j")
    assert (job.status, job.attempts) == ("queued", 0)
    assert store.floor_statuses("j") == [("pending", 0), ("pending", 0)]
    assert store.claim_next_floor().attempts == 1
