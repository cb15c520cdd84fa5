"""The SQLite store: WAL on a real file, schema version, idempotency, claims, recovery."""

from __future__ import annotations

import sqlite3

import pytest

from service.store import SCHEMA_VERSION, IdempotencyConflict, SchemaVersionError, SqliteStore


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
    assert store.schema_version() == SCHEMA_VERSION == 2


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


def test_recovery_requeues_running_jobs_uncharged_however_often_the_server_dies(store):
    store.create_job(job_id="j", request={}, plan={}, tasks=_tasks(1))
    for _ in range(10):  # a crash loop: each start claims the floor, then the server dies
        assert store.claim_next_floor().attempts == 1
        assert store.recover() == ["j"]
        assert store.get_job("j").status == "queued"
    assert store.floor_statuses("j") == [("pending", 0)]


def test_only_a_worker_death_is_charged_to_a_floor_and_only_by_its_claim(store):
    store.create_job(job_id="j", request={}, plan={}, tasks=_tasks(1))
    first = store.claim_next_floor()
    assert store.record_worker_loss("j", 0, attempt=first.attempts) == 1
    second = store.claim_next_floor()
    assert store.record_worker_loss("j", 0, attempt=first.attempts) is None  # a stale claim's report
    assert store.record_worker_loss("j", 0, attempt=second.attempts) == 2
    assert store.floor_statuses("j") == [("pending", 2)]


def test_a_version_1_database_is_migrated(tmp_path):

    from service.store.schema import SCHEMA

    path = tmp_path / "old.sqlite3"
    with sqlite3.connect(path) as old:
        old.executescript(SCHEMA)
        old.execute("INSERT INTO schema_version (version) VALUES (1)")
    migrated = SqliteStore(path)
    assert migrated.schema_version() == SCHEMA_VERSION == 2
    migrated.create_job(job_id="j", request={}, plan={}, tasks=_tasks(1))
    assert migrated.record_worker_loss("j", 0, attempt=migrated.claim_next_floor().attempts) == 1
    migrated.close()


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
