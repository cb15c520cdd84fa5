"""``agv-planner bench faults``: real servers under crashes, restarts, hostile bodies and load, with their figures.

Every case runs real processes on this machine: ``agv-planner serve`` servers on one PostgreSQL
server (``service.postgres_server``) or on a SQLite file, their worker processes, and loopback
clients. Each case returns one row: what was done and what was measured (jobs lost, jobs with two
results, jobs failed though they did nothing wrong, latencies). Traffic goes to 127.0.0.1 only,
bounded in count and time.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import random
import signal
import statistics
import threading
import time
from collections.abc import Callable
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

import h11
import httpx
import numpy as np
import psycopg

from planner_core.bench import random_boxes_building
from service.postgres_server import PostgresServer
from service.server_process import ServerProcess

logger = logging.getLogger(__name__)

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "scenario-1.json"
FINISHED = ("succeeded", "failed", "cancelled")
# A three-floor mission of Scenario 1 (its own), and a short one-floor drive.
SHORT_MISSION = {"start": {"level": 2, "x": 2.0, "y": 4.4, "heading": 0.0}, "goal": {"level": 2, "x": 5.0, "y": 4.6, "heading": 0.0}}


def _scenario() -> dict[str, Any]:
    return json.loads(SCENARIO.read_text())


def _any_server(servers: list[ServerProcess], call: Callable[[httpx.Client], httpx.Response], timeout_s: float = 120.0) -> httpx.Response:
    """Send ``call`` to whichever server answers (servers are being killed meanwhile)."""
    deadline = time.monotonic() + timeout_s
    while True:
        for server in random.sample(servers, len(servers)):
            try:
                with httpx.Client(base_url=server.url, timeout=10) as client:
                    response = call(client)
                if response.status_code < 500:
                    return response
            except httpx.HTTPError:
                pass
        if time.monotonic() > deadline:
            raise RuntimeError("no server answered")
        time.sleep(0.2)


def _wait_finished(servers: list[ServerProcess], job_ids: list[str], timeout_s: float) -> dict[str, dict[str, Any]]:
    deadline = time.monotonic() + timeout_s
    jobs: dict[str, dict[str, Any]] = {}
    while time.monotonic() < deadline:
        for job_id in job_ids:
            if job_id not in jobs or jobs[job_id]["status"] not in FINISHED:
                response = _any_server(servers, lambda client, j=job_id: client.get(f"/v1/trajectory-jobs/{j}"))
                jobs[job_id] = response.json() if response.status_code == 200 else {"status": f"http-{response.status_code}"}
        if all(job["status"] in FINISHED for job in jobs.values()) and len(jobs) == len(job_ids):
            break
        time.sleep(0.5)
    return jobs


def _floor_rows(url: str) -> dict[str, list[tuple[str, int, bool]]]:
    with psycopg.connect(url) as connection:
        rows = connection.execute("SELECT job_id, status, attempts, result IS NOT NULL FROM job_floors ORDER BY job_id, idx").fetchall()
    by_job: dict[str, list[tuple[str, int, bool]]] = {}
    for job_id, status, attempts, has_result in rows:
        by_job.setdefault(job_id, []).append((status, attempts, has_result))
    return by_job


def _job_figures(jobs: dict[str, dict[str, Any]], floors: dict[str, list[tuple[str, int, bool]]]) -> dict[str, Any]:
    """Lost (never finished), two results (a floor recorded twice, impossible by construction, counted anyway), failed, latency."""
    lost = [job_id for job_id, job in jobs.items() if job["status"] not in FINISHED]
    failed = [job_id for job_id, job in jobs.items() if job["status"] == "failed"]
    doubled = [job_id for job_id, job in jobs.items() if job.get("result") and len(job["result"]["floors"]) != len(floors.get(job_id, []))]
    latencies = [
        _seconds(job["finished_at"]) - _seconds(job["created_at"])
        for job in jobs.values()
        if job.get("finished_at") and job.get("created_at")
    ]
    return {
        "jobs": len(jobs),
        "lost": len(lost),
        "two_results": len(doubled),
        "failed": len(failed),
        "restarted_floors": sum(1 for rows in floors.values() for _, attempts, _ in rows if attempts > 1),
        "job_s_p50": round(statistics.median(latencies), 2) if latencies else None,
        "job_s_max": round(max(latencies), 2) if latencies else None,
    }


def _seconds(iso: str) -> float:
    from datetime import datetime

    return datetime.fromisoformat(iso.replace("Z", "+00:00")).timestamp()


def _servers(url: str, root: Path, count: int, **settings: str) -> list[ServerProcess]:
    return [
        ServerProcess(db=url, workers=1, log_path=root / f"server-{i}.log", settings={"lease_s": "3", **settings}).start()
        for i in range(count)
    ]


def _submit_all(servers: list[ServerProcess], count: int, body: dict[str, Any]) -> list[str]:
    """Submit ``count`` jobs, each under its own Idempotency-Key: a retry after a killed server's silence is the same job."""
    job_ids = []
    for index in range(count):
        headers = {"Idempotency-Key": f"job-{index}"}
        job_ids.append(
            _any_server(servers, lambda client, h=headers: client.post("/v1/trajectory-jobs", json=body, headers=h)).json()["id"]
        )
    return job_ids


def server_kills(pg: PostgresServer, root: Path, *, jobs: int, kills: int) -> dict[str, Any]:
    """Two servers, ``jobs`` three-floor jobs, ``kills`` SIGKILLs of a random server at random moments (each restarted)."""
    url = pg.new_database()
    servers = _servers(url, root, 2)
    try:
        _any_server(servers, lambda client: client.put("/v1/buildings/scenario-1", json=_scenario()))
        job_ids = _submit_all(servers, jobs, {"building_id": "scenario-1"})
        rng = random.Random(0)
        for _ in range(kills):
            time.sleep(rng.uniform(0.3, 1.5))
            index = rng.randrange(len(servers))
            victim = servers[index]
            victim.kill()
            servers[index] = ServerProcess(db=url, workers=1, log_path=victim.log_path, port=victim.port, settings=victim.settings).start()
        finished = _wait_finished(servers, job_ids, timeout_s=600)
        return {"case": f"2 servers on PostgreSQL, {jobs} jobs, {kills} server SIGKILLs", **_job_figures(finished, _floor_rows(url))}
    finally:
        for server in servers:
            server.stop()


def _poison_task(task: dict[str, Any]) -> dict[str, Any]:
    """A floor that kills its worker every time it runs."""
    if task.get("poison"):
        os._exit(3)
    return {"index": task["index"]}


def _assemble(plan: dict[str, Any], floor_results: list[dict[str, Any]], backend: str) -> tuple[dict[str, Any], None]:
    return {"floors": floor_results, "backend": backend}, None


def poison_floor(pg: PostgresServer) -> dict[str, Any]:
    """One job with a floor that kills its worker every time, next to a healthy job: the runner, store and workers as a server runs them."""
    from service.jobs.runner import JobRunner
    from service.jobs.worker_processes import WorkerProcessExecutor
    from service.store.postgres import PostgresStore

    store = PostgresStore(pg.new_database(), owner="bench")
    executor = WorkerProcessExecutor(2)
    store.create_job(job_id="poison", request={}, plan={}, tasks=[{"index": 0}, {"index": 1, "poison": True}])
    store.create_job(job_id="healthy", request={}, plan={}, tasks=[{"index": i} for i in range(3)])
    runner = JobRunner(
        store=store, executor=executor, task_function=_poison_task, assemble_function=_assemble, max_floor_attempts=3, idle_wait_s=0.05
    )
    runner.start()
    try:
        deadline = time.monotonic() + 120
        while not all(store.get_job(j).is_finished for j in ("poison", "healthy")) and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        runner.stop()
        executor.shutdown()
    poison, healthy = store.get_job("poison"), store.get_job("healthy")
    store.close()
    return {
        "case": "a poison floor (kills its worker every time) beside a healthy job",
        "poison_job": f"{poison.status} ({(poison.error or {}).get('type', '').rsplit(':', 1)[-1]})",
        "healthy_job": healthy.status,
        "worker_replacements": executor.replacements,
    }


def sigterm(pg: PostgresServer, root: Path) -> dict[str, Any]:
    """SIGTERM a server while it solves: how long it takes to exit, and whether its floors were handed back uncharged."""
    url = pg.new_database()
    (root / "sigterm").mkdir()
    (server,) = _servers(url, root / "sigterm", 1)
    try:
        _any_server([server], lambda client: client.put("/v1/buildings/scenario-1", json=_scenario()))
        job_ids = _submit_all([server], 3, {"building_id": "scenario-1"})
        while _any_server([server], lambda client: client.get(f"/v1/trajectory-jobs/{job_ids[0]}")).json()["status"] == "queued":
            time.sleep(0.05)
        started = time.monotonic()
        server.stop()
        exit_s = time.monotonic() - started
    finally:
        server.stop()
    rows = _floor_rows(url)
    running = sum(1 for floors in rows.values() for status, _, _ in floors if status == "running")
    (root / "sigterm-after").mkdir()
    (other,) = _servers(url, root / "sigterm-after", 1)
    try:
        finished = _wait_finished([other], job_ids, timeout_s=300)
    finally:
        other.stop()
    return {
        "case": "SIGTERM while solving, then another server",
        "exit_s": round(exit_s, 2),
        "floors_left_running": running,
        **_job_figures(finished, _floor_rows(url)),
    }


def postgres_restart(pg: PostgresServer, root: Path) -> dict[str, Any]:
    """Restart PostgreSQL while two servers solve: do they reconnect, and do the jobs finish?"""
    url = pg.new_database()
    (root / "pg-restart").mkdir()
    servers = _servers(url, root / "pg-restart", 2)
    try:
        _any_server(servers, lambda client: client.put("/v1/buildings/scenario-1", json=_scenario()))
        job_ids = _submit_all(servers, 10, {"building_id": "scenario-1"})
        time.sleep(1.0)
        started = time.monotonic()
        pg.restart()
        restart_s = time.monotonic() - started
        finished = _wait_finished(servers, job_ids, timeout_s=300)
        return {
            "case": "PostgreSQL restarted mid-run (2 servers, 10 jobs)",
            "restart_s": round(restart_s, 2),
            **_job_figures(finished, _floor_rows(url)),
        }
    finally:
        for server in servers:
            server.stop()


def worker_kill(pg: PostgresServer, root: Path) -> dict[str, Any]:
    """SIGKILL a worker process mid-solve: its floor is solved again, the job finishes."""
    url = pg.new_database()
    (root / "worker-kill").mkdir()
    (server,) = _servers(url, root / "worker-kill", 1)
    try:
        while server.log_path.read_text().count("warmed up") < 1:
            time.sleep(0.05)
        _any_server([server], lambda client: client.put("/v1/buildings/scenario-1", json=_scenario()))
        (job_id,) = _submit_all([server], 1, {"building_id": "scenario-1", "solver": {"n_intervals": 150, "auto_intervals": False}})
        while _any_server([server], lambda client: client.get(f"/v1/trajectory-jobs/{job_id}")).json()["status"] == "queued":
            time.sleep(0.05)
        time.sleep(0.3)
        victims = server.pool_worker_pids()
        os.kill(victims[0], signal.SIGKILL)
        finished = _wait_finished([server], [job_id], timeout_s=300)
        return {"case": "a worker SIGKILLed mid-solve", **_job_figures(finished, _floor_rows(url))}
    finally:
        server.stop()


def queue_limit(root: Path, *, at_once: int = 50, limit: int = 10) -> dict[str, Any]:
    """``at_once`` job POSTs at the same moment against a queue limit: 429s with Retry-After, and none of the accepted lost."""
    server = ServerProcess(db=root / "queue.sqlite3", workers=2, settings={"max_queued_jobs": str(limit)}).start()
    try:
        body = {"building": _scenario(), "mission": SHORT_MISSION}
        answers: list[httpx.Response] = []

        def post() -> None:
            with httpx.Client(base_url=server.url, timeout=60) as client:
                answers.append(client.post("/v1/trajectory-jobs", json=body))

        threads = [threading.Thread(target=post) for _ in range(at_once)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        accepted = [answer.json()["id"] for answer in answers if answer.status_code == 202]
        refused = [answer for answer in answers if answer.status_code == 429]
        finished = _wait_finished([server], accepted, timeout_s=300)
        return {
            "case": f"{at_once} jobs at once, queue limit {limit}",
            "accepted": len(accepted),
            "429": len(refused),
            "429_with_retry_after": sum(1 for answer in refused if "retry-after" in answer.headers),
            "other": len(answers) - len(accepted) - len(refused),
            "accepted_finished": sum(1 for job in finished.values() if job["status"] == "succeeded"),
        }
    finally:
        server.stop()


async def _open_loop(url: str, paths: list[str], rate_per_s: float, duration_s: float, connections: int = 32) -> tuple[list[float], int]:
    """GETs scheduled at a fixed rate (open loop) over ``connections`` keep-alive connections; latencies [ms] from each
    request's scheduled time (so a slow server is not hidden by a client that waits), and errors.

    HTTP/1.1 through h11 on asyncio streams: a light client, so that the figures are the server's
    (httpx's client alone added tens of ms at the 99th percentile on this 2-core machine).
    """
    host, port = url.removeprefix("http://").split(":")
    latencies: list[float] = []
    errors = 0
    queue: asyncio.Queue[tuple[float, str] | None] = asyncio.Queue()

    async def connection_loop() -> None:
        nonlocal errors
        reader, writer = await asyncio.open_connection(host, int(port))
        connection = h11.Connection(h11.CLIENT)
        while (item := await queue.get()) is not None:
            scheduled, path = item
            try:
                writer.write(connection.send(h11.Request(method="GET", target=path, headers=[("Host", host)])))
                writer.write(connection.send(h11.EndOfMessage()))
                status = 0
                while True:
                    event = connection.next_event()
                    if event is h11.NEED_DATA:
                        connection.receive_data(await reader.read(65536))
                    elif isinstance(event, h11.Response):
                        status = event.status_code
                    elif isinstance(event, h11.EndOfMessage):
                        break
                connection.start_next_cycle()
                if status != 200:
                    errors += 1
            except (OSError, h11.ProtocolError):
                errors += 1
                writer.close()
                reader, writer = await asyncio.open_connection(host, int(port))
                connection = h11.Connection(h11.CLIENT)
            latencies.append(1000 * (time.perf_counter() - scheduled))
        writer.close()

    workers = [asyncio.create_task(connection_loop()) for _ in range(connections)]
    start = time.perf_counter()
    for i in range(int(rate_per_s * duration_s)):
        scheduled = start + i / rate_per_s
        delay = scheduled - time.perf_counter()
        if delay > 0:
            await asyncio.sleep(delay)
        queue.put_nowait((scheduled, paths[i % len(paths)]))
    for _ in workers:
        queue.put_nowait(None)
    await asyncio.gather(*workers)
    return latencies, errors


def load(root: Path, *, rate_per_s: float = 200, duration_s: float = 60) -> dict[str, Any]:
    """GETs at a fixed rate while both workers solve: p50/p99 latency and errors."""
    server = ServerProcess(db=root / "load.sqlite3", workers=2).start()
    try:
        with httpx.Client(base_url=server.url, timeout=60) as client:
            client.put("/v1/buildings/scenario-1", json=_scenario())
            heavy = {"building_id": "scenario-1", "solver": {"n_intervals": 150, "auto_intervals": False}}
            job_ids = [client.post("/v1/trajectory-jobs", json=heavy).json()["id"] for _ in range(int(duration_s // 4) + 4)]
        paths = ["/healthz", "/v1/buildings", *[f"/v1/trajectory-jobs/{job_id}" for job_id in job_ids[:5]]]
        latencies, errors = asyncio.run(_open_loop(server.url, paths, rate_per_s, duration_s))
    finally:
        server.stop()
    return {
        "case": f"{rate_per_s:g} GET/s for {duration_s:g} s while both workers solve",
        "requests": len(latencies),
        "errors": errors,
        "p50_ms": round(float(np.percentile(latencies, 50)), 1),
        "p99_ms": round(float(np.percentile(latencies, 99)), 1),
    }


def _peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def hostile(root: Path) -> list[dict[str, Any]]:
    """The hostile cases on one SQLite server: the 1,250-rectangle PUT, the uncapped solver body, a cancel mid-solve."""
    server = ServerProcess(db=root / "hostile.sqlite3", workers=2).start()
    rows = []
    try:
        before_mb = _peak_rss_mb(server.process.pid)
        health_ms: list[float] = []
        done = threading.Event()

        def probe() -> None:
            with httpx.Client(base_url=server.url, timeout=30) as client:
                while not done.is_set():
                    started = time.perf_counter()
                    client.get("/healthz")
                    health_ms.append(1000 * (time.perf_counter() - started))
                    time.sleep(0.1)

        prober = threading.Thread(target=probe)
        prober.start()
        started = time.perf_counter()
        with httpx.Client(base_url=server.url, timeout=300) as client:
            status = client.put("/v1/buildings/boxes", json=random_boxes_building(1250, 100.0)).status_code
        put_s = time.perf_counter() - started
        done.set()
        prober.join()
        rows.append(
            {
                "case": "PUT of a 100 m floor with 1,250 rectangles",
                "status": status,
                "put_s": round(put_s, 2),
                "server_peak_rss_mb": round(_peak_rss_mb(server.process.pid)),
                "server_rss_before_mb": round(before_mb),
                "healthz_max_ms": round(max(health_ms), 1),
                "healthz_probes": len(health_ms),
            }
        )
        with httpx.Client(base_url=server.url, timeout=60) as client:
            hostile_solver = {
                "n_intervals": 400,
                "auto_intervals": False,
                "stage2": {"tol": 1e-300, "max_iter": 1_000_000, "max_cpu_time_s": 1e9, "max_wall_time_s": 1e9},
            }
            refused = client.post("/v1/trajectory-jobs", json={"building": _scenario(), "solver": hostile_solver})
            rows.append(
                {
                    "case": "the uncapped solver body",
                    "status": refused.status_code,
                    "type": refused.json().get("type", "").rsplit(":", 1)[-1],
                }
            )
            while server.log_path.read_text().count("warmed up") < 2:
                time.sleep(0.05)
            client.put("/v1/buildings/scenario-1", json=_scenario())
            job_id = client.post(
                "/v1/trajectory-jobs", json={"building_id": "scenario-1", "solver": {"n_intervals": 200, "auto_intervals": False}}
            ).json()["id"]
            while client.get(f"/v1/trajectory-jobs/{job_id}").json()["status"] == "queued":
                time.sleep(0.02)
            time.sleep(0.3)
            busy = set(server.pool_worker_pids())
            started = time.perf_counter()
            status = client.post(f"/v1/trajectory-jobs/{job_id}/cancel").json()["status"]
            answered_s = time.perf_counter() - started
            while busy <= set(server.pool_worker_pids()) and time.perf_counter() - started < 30:
                time.sleep(0.01)
            rows.append(
                {
                    "case": "cancel of a running job",
                    "status": status,
                    "answered_s": round(answered_s, 3),
                    "worker_ended_s": round(time.perf_counter() - started, 2),
                }
            )
    finally:
        server.stop()
    return rows


def run_faults_bench(*, quick: bool = False) -> list[dict[str, Any]]:
    """Every case, one row each (``quick``: fewer jobs and kills, 10 s of load)."""
    rows: list[dict[str, Any]] = []
    with TemporaryDirectory(prefix="agv-faults-") as directory, PostgresServer() as pg:
        root = Path(directory)
        rows.append(server_kills(pg, root, jobs=10 if quick else 40, kills=5 if quick else 20))
        rows.append(poison_floor(pg))
        rows.append(sigterm(pg, root))
        rows.append(postgres_restart(pg, root))
        rows.append(worker_kill(pg, root))
        rows.append(queue_limit(root))
        rows.append(load(root, duration_s=10 if quick else 60))
        rows += hostile(root)
    return rows
