"""``agv-planner bench faults --quick`` keeps its promises (slow: several real servers for a few minutes; run with -m slow)."""

from __future__ import annotations

import pytest

from service.bench_faults import run_faults_bench


@pytest.mark.slow
def test_the_fault_cases_lose_nothing_and_fail_only_the_poison():
    rows = {row["case"].split(",")[0].split(" (")[0]: row for row in run_faults_bench(quick=True)}
    for case in ("2 servers on PostgreSQL", "SIGTERM while solving", "PostgreSQL restarted mid-run", "a worker SIGKILLed mid-solve"):
        row = rows[case]
        assert (row["lost"], row["two_results"], row["failed"]) == (0, 0, 0), row
    poison = rows["a poison floor"]
    assert poison["poison_job"] == "failed (worker-lost)" and poison["healthy_job"] == "succeeded"
    queue = next(row for name, row in rows.items() if name.startswith("50 jobs at once"))
    assert queue["429"] == queue["429_with_retry_after"] > 0 and queue["accepted_finished"] == queue["accepted"] and queue["other"] == 0
    assert rows["the uncapped solver body"]["status"] == 422
    assert rows["cancel of a running job"]["status"] == "cancelled"
    assert rows["PUT of a 100 m floor with 1"]["status"] == 201
