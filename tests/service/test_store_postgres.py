"""The PostgreSQL store against a real server: schema, rows, leases, fenced writes, limits across servers."""

from __future__ import annotations

import threading
import time

import psycopg
import pytest

from service.store import IdempotencyConflict, QueueFull, StoreUnavailable
from service.store.postgres import SCHEMA_VERSION, PostgresSchemaError, PostgresStore


def store(url: str, owner: str, **options) -> PostgresStore:
    return PostgresStore(url, owner=owner, **options)


def job(store_: PostgresStore, job_id: str, floors: int = 1, **options):
    return store_.create_job(job_id=job_id, request={}, plan={}, tasks=[{"level": i} for i in range(floors)], **options)


def test_a_new_database_gets_the_schema_once_and_a_newer_one_is_refused(postgres_url):
    first, second = store(postgres_url, "a"), store(postgres_url, "b")  # the second finds it migrated
    assert first.schema_version() == second.schema_version() == SCHEMA_VERSION
    with psycopg.connect(postgres_url, autocommit=True) as connection:
        connection.execute("INSERT INTO schema_version (version) VALUES (99)")
    with pytest.raises(PostgresSchemaError, match="99"):
        store(postgres_url, "c")
    first.close()
    second.close()


def test_buildings_are_stored_replaced_listed_and_deleted(postgres_url):
    shared = store(postgres_url, "a")
    record, created = shared.put_building("b-2", {"name": "two"}, "h2")
    assert created and record.created_at == record.updated_at
    time.sleep(0.01)
    replaced, created = shared.put_building("b-2", {"name": "two again"}, "h3")
    assert not created and replaced.created_at == record.created_at and replaced.updated_at > record.updated_at
    shared.put_building("b-1", {"name": "one"}, "h1")
    assert [b.id for b in shared.list_buildings(limit=10)] == ["b-1", "b-2"]
    assert [b.id for b in shared.list_buildings(limit=10, after_id="b-1")] == ["b-2"]
    assert shared.get_building("b-2").body == {"name": "two again"}
    assert shared.delete_building("b-2") and not shared.delete_building("b-2") and shared.get_building("b-2") is None
    shared.close()


def test_a_claim_holds_a_floor_under_a_lease_and_only_its_holder_writes(postgres_url):
    a, b = store(postgres_url, "a", lease_s=0.5), store(postgres_url, "b", lease_s=0.5)
    job(a, "j1")
    claim = a.claim_next_floor()
    assert claim is not None and claim.attempts == 1 and b.claim_next_floor() is None  # held
    time.sleep(0.3)
    assert a.renew_leases() == 1
    time.sleep(0.3)
    assert b.claim_next_floor() is None  # renewed: still a's
    time.sleep(0.6)  # a stops renewing (its server died)
    taken = b.claim_next_floor()
    assert taken is not None and (taken.job_id, taken.index, taken.attempts) == ("j1", 0, 2)
    assert a.finish_floor("j1", 0, {"by": "a"}, attempt=1).floors_done == 0  # a's late answer is dropped
    assert b.finish_floor("j1", 0, {"by": "b"}, attempt=2).floors_done == 1
    assert b.floor_results("j1") == [{"by": "b"}]
    a.close()
    b.close()


def test_a_takeover_is_not_charged_a_worker_death_is(postgres_url):
    a, b = store(postgres_url, "a", lease_s=0.2), store(postgres_url, "b", lease_s=0.2)
    job(a, "j1")
    first = a.claim_next_floor()
    time.sleep(0.4)  # a's server died: b takes the floor over, uncharged
    taken = b.claim_next_floor()
    assert taken.attempts == 2 and a.record_worker_loss("j1", 0, attempt=first.attempts) is None  # a's claim is gone
    assert b.record_worker_loss("j1", 0, attempt=taken.attempts) == 1  # b saw its worker die: charged once
    with psycopg.connect(postgres_url) as connection:
        row = connection.execute("SELECT status, worker_losses FROM job_floors WHERE job_id = 'j1'").fetchone()
    assert row == ("pending", 1)
    a.close()
    b.close()


def test_a_clean_stop_hands_its_floors_back_uncharged(postgres_url):
    a, b = store(postgres_url, "a"), store(postgres_url, "b")
    job(a, "j1", floors=2)
    assert a.claim_next_floor() is not None and b.claim_next_floor() is not None
    assert a.release_running() == ["j1"]
    assert a.floor_statuses("j1") == [("pending", 0), ("running", 1)]  # b's floor stays b's
    again = b.claim_next_floor()
    assert (again.index, again.attempts) == (0, 1)
    a.close()
    b.close()


def test_two_servers_never_claim_the_same_floor(postgres_url):
    stores = [store(postgres_url, name) for name in ("a", "b")]
    job(stores[0], "j1", floors=20)
    claimed: list[tuple[str, int]] = []

    def claim_all(shared: PostgresStore) -> None:
        while (claim := shared.claim_next_floor()) is not None:
            claimed.append((claim.job_id, claim.index))

    threads = [threading.Thread(target=claim_all, args=(shared,)) for shared in stores]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sorted(claimed) == [("j1", i) for i in range(20)]
    for shared in stores:
        shared.close()


def test_the_queue_limit_and_idempotency_keys_hold_across_servers(postgres_url):
    stores = [store(postgres_url, name) for name in ("a", "b")]
    outcomes: list[str] = []

    def submit(shared: PostgresStore, index: int) -> None:
        try:
            job(shared, f"j{index}", max_unfinished_jobs=3)
            outcomes.append("created")
        except QueueFull:
            outcomes.append("full")

    threads = [threading.Thread(target=submit, args=(stores[i % 2], i)) for i in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sorted(outcomes) == ["created"] * 3 + ["full"] * 5
    first, created = job(stores[0], "k1", idempotency_key="key", body_hash="h")
    again, created_again = job(stores[1], "k2", idempotency_key="key", body_hash="h")
    assert created and not created_again and again.id == first.id == "k1"
    with pytest.raises(IdempotencyConflict):
        job(stores[1], "k3", idempotency_key="key", body_hash="other")
    for shared in stores:
        shared.close()


def test_a_restarted_postgres_is_reconnected(postgres_server, postgres_url):
    shared = store(postgres_url, "a")
    job(shared, "j1")
    postgres_server.restart()
    deadline = time.monotonic() + 30
    while True:  # a call may meet the old, broken connection once: unavailable, not an error of the request
        try:
            assert shared.get_job("j1").status == "queued"
            break
        except StoreUnavailable:
            assert time.monotonic() < deadline
            time.sleep(0.2)
    shared.close()
