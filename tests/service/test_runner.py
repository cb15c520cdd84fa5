"""The job runner over real executors: floors run in worker processes, a dead worker is survived."""

from __future__ import annotations

import time

import pytest

from service.jobs.runner import JobRunner
from service.jobs.worker_processes import WorkerProcessExecutor
from service.store import SqliteStore
from tests.service import tasks
from tests.service.conftest import wait_for


@pytest.fixture
def store(tmp_path):
    store = SqliteStore(tmp_path / "jobs.sqlite3")
    yield store
    store.close()


@pytest.fixture(scope="module")
def pool():
    executor = WorkerProcessExecutor(2, context="spawn")
    yield executor
    executor.shutdown()


def _runner(store, pool, task_function, **kwargs):
    runner = JobRunner(
        store=store, executor=pool, task_function=task_function, assemble_function=tasks.assemble, idle_wait_s=0.05, **kwargs
    )
    runner.start()
    return runner


def _finished(store, job_id):
    job = store.get_job(job_id)
    return job if job.is_finished else None


def test_floors_run_in_worker_processes_and_results_keep_floor_order(store, pool):
    store.create_job(job_id="j", request={}, plan={"exits": ["e1"]}, tasks=[{"index": i, "n": 1000 * (3 - i)} for i in range(3)])
    runner = _runner(store, pool, tasks.cpu_task)
    try:
        job = wait_for(lambda: _finished(store, "j"))
    finally:
        runner.stop()
    assert job.status == "succeeded"
    assert job.floors_done == job.floors_total == 3
    assert [floor["index"] for floor in job.result["floors"]] == [0, 1, 2]
    assert job.result["backend"] == "process-pool"
    assert job.result["plan"] == {"exits": ["e1"]}


def test_a_job_whose_floors_all_finished_before_a_crash_is_assembled_after_restart(store, pool):
    store.create_job(job_id="j", request={}, plan={"exits": ["e1"]}, tasks=[{"index": i} for i in range(2)])
    for _ in range(2):
        claim = store.claim_next_floor()
        store.finish_floor(claim.job_id, claim.index, {"index": claim.index, "solved": "before the crash"})
    # The server died here, between the last floor's commit and the job's result.
    assert store.recover() == ["j"]
    runner = _runner(store, pool, tasks.failing_task)  # a floor solved again would fail the job
    try:
        job = wait_for(lambda: _finished(store, "j"), timeout_s=10.0)
    finally:
        runner.stop()
    assert job.status == "succeeded"
    assert job.result["floors"] == [{"index": 0, "solved": "before the crash"}, {"index": 1, "solved": "before the crash"}]


def test_a_worker_that_dies_is_replaced_and_its_floor_is_requeued(store, tmp_path):
    executor = WorkerProcessExecutor(1, context="spawn")
    marker = tmp_path / "crash-marker"
    store.create_job(job_id="j", request={}, plan={}, tasks=[{"index": 0, "marker": str(marker)}, {"index": 1, "marker": str(marker)}])
    runner = _runner(store, executor, tasks.crash_once_task)
    try:
        job = wait_for(lambda: _finished(store, "j"))
    finally:
        runner.stop()
        executor.shutdown()
    assert marker.exists()
    assert job.status == "succeeded", job.error
    assert executor.replacements >= 1
    assert max(attempts for _status, attempts in store.floor_statuses("j")) == 2


def test_a_floor_whose_worker_always_dies_fails_the_job_as_worker_lost(store):
    executor = WorkerProcessExecutor(1, context="spawn")
    store.create_job(job_id="j", request={}, plan={}, tasks=[{"index": 0}])
    runner = _runner(store, executor, tasks.always_crash_task, max_floor_attempts=2)
    try:
        job = wait_for(lambda: _finished(store, "j"))
    finally:
        runner.stop()
        executor.shutdown()
    assert job.status == "failed"
    assert job.error["type"] == "urn:agv-planner:problem:worker-lost"
    assert job.error["detail"].startswith("floor 0 lost its worker on 2 attempts (")


def test_a_task_that_raises_fails_the_job_with_the_reason(store, pool):
    store.create_job(job_id="j", request={}, plan={}, tasks=[{"index": 0}])
    runner = _runner(store, pool, tasks.failing_task)
    try:
        job = wait_for(lambda: _finished(store, "j"))
    finally:
        runner.stop()
    assert job.status == "failed"
    assert job.error["type"].endswith("solve-failed")
    assert job.error["detail"].startswith("floor 0: ValueError: floor 0 cannot be solved")


def test_a_problem_names_a_mission_floor_by_its_level_not_its_place_in_the_job(store, pool):
    store.create_job(job_id="j", request={}, plan={}, tasks=[{"index": 0, "level": 7}])
    runner = _runner(store, pool, tasks.failing_task)
    try:
        job = wait_for(lambda: _finished(store, "j"))
    finally:
        runner.stop()
    assert job.error["detail"].startswith("level 7: ValueError: floor 0 cannot be solved"), job.error


def test_cancel_while_running_leaves_unstarted_floors_unsolved(store, pool, tmp_path):
    started = tmp_path / "started"
    started.mkdir()
    floor_tasks = [{"index": i, "sleep_s": 0.6, "started_dir": str(started), "job_tag": "j"} for i in range(6)]
    store.create_job(job_id="j", request={}, plan={}, tasks=floor_tasks)
    runner = _runner(store, pool, tasks.cpu_task)
    try:
        wait_for(lambda: store.get_job("j").status == "running")
        store.request_cancel("j")
        runner.notify()
        job = wait_for(lambda: _finished(store, "j"))
        time.sleep(1.0)
    finally:
        runner.stop()
    assert job.status == "cancelled"
    assert job.result is None
    solved = len(list(started.iterdir()))
    assert solved <= 2, f"{solved} floors ran after cancel; at most the two in flight may"
    assert [status for status, _ in store.floor_statuses("j")].count("done") == 0


def test_twenty_jobs_all_finish_once(store, pool):
    for number in range(20):
        store.create_job(job_id=f"job-{number:02d}", request={}, plan={"n": number}, tasks=[{"index": i, "n": 2000} for i in range(3)])
    runner = _runner(store, pool, tasks.cpu_task)
    try:
        wait_for(lambda: all(job.is_finished for job in store.list_jobs(limit=100)), timeout_s=120)
    finally:
        runner.stop()
    jobs = store.list_jobs(limit=100)
    assert len(jobs) == 20 and len({job.id for job in jobs}) == 20
    assert {job.status for job in jobs} == {"succeeded"}
    assert all(job.result["plan"]["n"] == int(job.id[-2:]) and len(job.result["floors"]) == 3 for job in jobs)


@pytest.fixture
def dask_cluster():
    """A real local Dask cluster with one single-threaded worker process under a nanny (which restarts it).

    ``allowed-failures`` 1: the scheduler gives a task up (``KilledWorker``) once it has killed
    two workers, instead of the default four, to keep the test short.
    """
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None) as cluster:
            yield cluster


def test_a_dask_worker_that_dies_is_restarted_and_its_floor_rescheduled(store, tmp_path, dask_cluster):
    from service.jobs.executors import DaskFloorExecutor

    executor = DaskFloorExecutor(dask_cluster.scheduler_address)
    marker = tmp_path / "crash-marker"
    store.create_job(job_id="j", request={}, plan={}, tasks=[{"index": 0, "marker": str(marker)}, {"index": 1, "marker": str(marker)}])
    runner = _runner(store, executor, tasks.crash_once_task)
    try:
        job = wait_for(lambda: _finished(store, "j"), timeout_s=120)
    finally:
        runner.stop()
        executor.shutdown()
    assert marker.exists(), "no worker died"
    assert job.status == "succeeded", job.error
    assert job.result["backend"] == "dask"
    assert [floor["index"] for floor in job.result["floors"]] == [0, 1]
    # Dask rescheduled the floor itself: the runner saw one attempt per floor.
    assert [attempts for _status, attempts in store.floor_statuses("j")] == [1, 1]


def test_a_floor_that_kills_every_dask_worker_fails_the_job_as_worker_lost(store, dask_cluster):
    from service.jobs.executors import DaskFloorExecutor

    executor = DaskFloorExecutor(dask_cluster.scheduler_address)
    store.create_job(job_id="j", request={}, plan={}, tasks=[{"index": 0}])
    runner = _runner(store, executor, tasks.always_crash_task, max_floor_attempts=1)
    try:
        job = wait_for(lambda: _finished(store, "j"), timeout_s=120)
    finally:
        runner.stop()
        executor.shutdown()
    assert job.status == "failed"
    assert job.error["type"] == "urn:agv-planner:problem:worker-lost"
    # The runner tried once; Dask itself lost two workers on it, and its reason is quoted.
    assert job.error["detail"].startswith("floor 0 lost its worker on 1 attempt (") and job.error["detail"].endswith(")")
