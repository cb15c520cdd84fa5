"""Run ``agv-planner serve`` as a child process on a free loopback port (for benchmarks and tests)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx


def free_loopback_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


class ServerProcess:
    """A real server process in its own session, so that a hard kill takes its pool workers with it."""

    def __init__(
        self,
        *,
        db: Path | str,
        workers: int = 2,
        dask_scheduler: str | None = None,
        log_path: Path | None = None,
        port: int | None = None,
        settings: dict[str, str] | None = None,
    ) -> None:
        self.db = db
        self.settings = settings or {}  # more settings, as AGV_PLANNER_<NAME> variables (names without the prefix)
        self.workers = workers
        self.dask_scheduler = dask_scheduler
        self.port = port or free_loopback_port()
        self.url = f"http://127.0.0.1:{self.port}"
        if log_path is None and not isinstance(db, Path):
            raise ValueError("a server on a database URL needs a log_path")
        self.log_path = log_path or Path(db).with_suffix(".log")
        self.process: subprocess.Popen[bytes] | None = None

    def start(self, timeout_s: float = 60.0) -> ServerProcess:
        """Start the server and wait until ``/healthz`` answers."""
        command = [
            sys.executable,
            "-m",
            "service.cli",
            "serve",
            "--host",
            "127.0.0.1",
            "--port",
            str(self.port),
            "--db",
            str(self.db),
            "--workers",
            str(self.workers),
        ]
        if self.dask_scheduler:
            command += ["--dask-scheduler", self.dask_scheduler]
        log = open(self.log_path, "ab")  # noqa: SIM115 - the child owns it for its lifetime
        environment = {**os.environ, **{f"AGV_PLANNER_{name.upper()}": value for name, value in self.settings.items()}}
        self.process = subprocess.Popen(
            command,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            cwd=Path(__file__).resolve().parent.parent,
            env=environment,
        )
        log.close()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"server exited with {self.process.returncode}; see {self.log_path}")
            try:
                if httpx.get(self.url + "/healthz", timeout=1.0).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        self.stop()
        raise RuntimeError(f"server did not answer within {timeout_s} s; see {self.log_path}")

    def child_pids(self) -> list[int]:
        """Process ids of the server's direct children (pool workers and the resource tracker)."""
        assert self.process is not None
        pids: list[int] = []
        # Each thread lists the children it started: pool workers are started from the runner thread.
        for children in Path(f"/proc/{self.process.pid}/task").glob("*/children"):
            try:
                pids.extend(int(pid) for pid in children.read_text().split())
            except OSError:
                continue
        return pids

    def pool_worker_pids(self) -> list[int]:
        """Children that are multiprocessing pool workers (not the resource tracker)."""
        workers = []
        for pid in self.child_pids():
            try:
                command = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")
            except OSError:
                continue
            if b"spawn_main" in command or b"forkserver" in command:
                workers.append(pid)
        return workers

    def kill(self) -> None:
        """SIGKILL the server and everything in its session (a crash)."""
        if self.process is not None and self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(timeout=30)

    def stop(self, timeout_s: float = 20.0) -> None:
        """Ask the server to stop (SIGTERM), then kill what is left of its session."""
        if self.process is None:
            return
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(self.process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.process.wait(timeout=30)

    def __enter__(self) -> ServerProcess:
        return self.start()

    def __exit__(self, *_exc: object) -> None:
        self.stop()
