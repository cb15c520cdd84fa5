"""``agv-planner bench service``: job throughput with 1 and 2 pool workers, GET latency under a bounded load.

Each case starts a real ``agv-planner serve`` on a free loopback port with a fresh database.
Throughput: submit a batch of Scenario 1 jobs (8) at once and time until the last one finishes (the
pool's workers are warmed by one job first, so process start-up and NLP builds are not counted).
Latency: ``GET /v1/trajectory-jobs/{id}`` of a finished Scenario 1 job, sent open-loop at a fixed
rate by a few client threads; each latency is measured from the request's *scheduled* send time, so
a stalled server cannot hide queueing delay (no coordinated omission). Measured once with the
server idle and once while both pool workers are solving.
"""

from __future__ import annotations

import json
import os
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from service.server_process import ServerProcess

SCENARIO_1 = Path(__file__).resolve().parent.parent / "scenarios" / "scenario-1.json"
FINISHED = ("succeeded", "failed", "cancelled")


def _wait(client: httpx.Client, job_ids: list[str], timeout_s: float) -> list[dict[str, Any]]:
    deadline = time.monotonic() + timeout_s
    pending, done = list(job_ids), {}
    while pending and time.monotonic() < deadline:
        for job_id in list(pending):
            job = client.get(f"/v1/trajectory-jobs/{job_id}").json()
            if job["status"] in FINISHED:
                done[job_id] = job
                pending.remove(job_id)
        time.sleep(0.1)
    if pending:
        raise RuntimeError(f"{len(pending)} jobs unfinished after {timeout_s} s")
    return [done[job_id] for job_id in job_ids]


def _submit(client: httpx.Client, body: dict[str, Any], count: int) -> list[str]:
    ids = []
    for _ in range(count):
        response = client.post("/v1/trajectory-jobs", json=body)
        if response.status_code != 202:
            raise RuntimeError(f"job submission refused: {response.status_code} {response.text[:500]}")
        ids.append(response.json()["id"])
    return ids


def throughput(workers: int, jobs: int, workdir: Path) -> dict[str, Any]:
    """Scenario 1 jobs per minute with ``workers`` pool workers."""
    body = {"building": json.loads(SCENARIO_1.read_text())}
    with (
        ServerProcess(db=workdir / f"throughput-{workers}.sqlite3", workers=workers) as server,
        httpx.Client(base_url=server.url, timeout=60) as client,
    ):
        _wait(client, _submit(client, body, workers), timeout_s=600)  # warm-up: every worker built its NLPs
        started = time.perf_counter()
        finished = _wait(client, _submit(client, body, jobs), timeout_s=1200)
        wall_s = time.perf_counter() - started
    succeeded = sum(job["status"] == "succeeded" for job in finished)
    cpu_s = sum(job["result"]["cpu_time_s_total"] for job in finished if job["status"] == "succeeded")
    return {
        "case": f"throughput, {workers} worker(s)",
        "workers": workers,
        "jobs": jobs,
        "succeeded": succeeded,
        "wall_s": round(wall_s, 2),
        "jobs_per_min": round(60.0 * jobs / wall_s, 2),
        "solver_cpu_s_per_job": round(cpu_s / max(1, succeeded), 2),
    }


def _open_loop_gets(url: str, rate_per_s: float, duration_s: float, threads: int = 4) -> tuple[np.ndarray, int]:
    """Latencies [s] of GETs sent at ``rate_per_s`` for ``duration_s``; returns them and the error count."""
    latencies: list[float] = []
    errors = [0]
    lock = threading.Lock()
    start = time.perf_counter() + 0.2
    interval_s = threads / rate_per_s
    count_per_thread = int(duration_s * rate_per_s / threads)

    def run(offset: int) -> None:
        local, failed = [], 0
        with httpx.Client(timeout=10) as client:
            for k in range(count_per_thread):
                scheduled = start + (k + offset / threads) * interval_s
                delay = scheduled - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                try:
                    ok = client.get(url).status_code == 200
                except httpx.HTTPError:
                    ok = False
                local.append(time.perf_counter() - scheduled)
                failed += not ok
        with lock:
            latencies.extend(local)
            errors[0] += failed

    pool = [threading.Thread(target=run, args=(offset,)) for offset in range(threads)]
    for thread in pool:
        thread.start()
    for thread in pool:
        thread.join()
    return np.asarray(latencies), errors[0]


def latency(rate_per_s: float, duration_s: float, workdir: Path, background_jobs: int) -> list[dict[str, Any]]:
    """p50/p99 of GET one job, idle and while both workers solve."""
    body = {"building": json.loads(SCENARIO_1.read_text())}
    rows = []
    with ServerProcess(db=workdir / "latency.sqlite3", workers=2) as server, httpx.Client(base_url=server.url, timeout=60) as client:
        job_id = _submit(client, body, 1)[0]
        _wait(client, [job_id], timeout_s=600)
        url = f"{server.url}/v1/trajectory-jobs/{job_id}"
        size_kb = len(client.get(url).content) / 1024
        for load in ("idle", "2 workers solving"):
            background = _submit(client, body, background_jobs) if load != "idle" else []
            values, failed = _open_loop_gets(url, rate_per_s, duration_s)
            busy = [client.get(f"/v1/trajectory-jobs/{job_id}").json()["status"] for job_id in background]
            rows.append(
                {
                    "case": f"GET job latency, {load}",
                    "rate_per_s": rate_per_s,
                    "duration_s": duration_s,
                    "requests": len(values),
                    "errors": failed,
                    "body_kb": round(size_kb, 1),
                    "p50_ms": round(1000 * float(np.percentile(values, 50)), 2),
                    "p99_ms": round(1000 * float(np.percentile(values, 99)), 2),
                    "max_ms": round(1000 * float(values.max()), 2),
                    "workers_busy_to_the_end": bool(background) and any(status not in FINISHED for status in busy),
                }
            )
            if background:
                _wait(client, background, timeout_s=900)
    return rows


def run_service_bench(*, quick: bool = False) -> list[dict[str, Any]]:
    """All service benchmark rows."""
    jobs = 2 if quick else 8
    duration_s = 3.0 if quick else 10.0
    with tempfile.TemporaryDirectory(prefix="agv-bench-") as directory:
        workdir = Path(directory)
        one = throughput(1, jobs, workdir)
        two = throughput(2, jobs, workdir)
        two["speed_up_vs_1"] = round(two["jobs_per_min"] / one["jobs_per_min"], 2)
        # Enough background jobs to keep both workers solving through the whole latency window.
        background_jobs = max(4, int(2.0 * duration_s * two["jobs_per_min"] / 60.0) + 2)
        rows = [one, two, *latency(200.0, duration_s, workdir, background_jobs)]
    # Other processes on the machine take CPU from the workers: say how busy it was.
    load_1m = round(os.getloadavg()[0], 2)
    return [{**row, "load_avg_1m_after": load_1m} for row in rows]
