"""Geometry work queues behind a few worker threads while the server keeps answering (a real uvicorn process)."""

from __future__ import annotations

import threading
import time

import httpx

from planner_core.bench import random_boxes_building
from service.server_process import ServerProcess


def test_health_and_reads_are_answered_while_puts_wait_for_geometry_slots(tmp_path):
    with ServerProcess(db=tmp_path / "agv.sqlite3", workers=1, settings={"max_concurrent_geometry": "1"}) as server:
        finished: list[float] = []
        statuses: list[int] = []

        def put(index: int) -> None:
            with httpx.Client(base_url=server.url, timeout=120) as client:
                statuses.append(client.put(f"/v1/buildings/boxes-{index}", json=random_boxes_building(600, 40.0, index)).status_code)
            finished.append(time.monotonic())

        threads = [threading.Thread(target=put, args=(index,)) for index in range(3)]
        for thread in threads:
            thread.start()
        time.sleep(0.5)  # the PUTs are in: one computing, two waiting for the slot
        answered = []
        with httpx.Client(base_url=server.url, timeout=10) as client:
            for _ in range(5):
                assert client.get("/healthz").status_code == 200
                assert client.get("/v1/buildings").status_code == 200
                answered.append(time.monotonic())
        for thread in threads:
            thread.join()
        assert statuses == [201, 201, 201]
        # Every probe came back while PUTs were still queued behind the one slot.
        assert max(answered) < max(finished), (answered, finished)


def test_a_stalled_body_is_answered_408_and_its_connection_closed(tmp_path):
    import socket

    with ServerProcess(db=tmp_path / "agv.sqlite3", workers=1, settings={"body_timeout_s": "1"}) as server:
        with socket.create_connection(("127.0.0.1", server.port), timeout=10) as connection:
            connection.sendall(
                b'PUT /v1/buildings/slow HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 1000\r\n\r\n{"name"'
            )
            answer = b""
            while chunk := connection.recv(65536):  # the server closes the connection after its answer
                answer += chunk
        head, _, body = answer.partition(b"\r\n\r\n")
        assert head.startswith(b"HTTP/1.1 408") and b"connection: close" in head.lower()
        assert b"body-timeout" in body and b"AGV_PLANNER_BODY_TIMEOUT_S" in body
        assert httpx.get(server.url + "/healthz").status_code == 200
