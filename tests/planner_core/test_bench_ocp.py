import pytest

from planner_core.bench_ocp import summarise


def _row(method: str, cpu_time_s: float, status: str = "optimal", build_time_s: float = 0.0) -> dict:
    return {"method": method, "status": status, "cpu_time_s": cpu_time_s, "build_time_s": build_time_s}


def test_the_summary_compares_every_method_with_the_hierarchical_one_in_the_same_run():
    rows = [
        _row("hierarchical", 0.2, build_time_s=0.05),
        _row("hierarchical", 0.4),
        _row("hierarchical", 0.3),
        _row("direct", 1.0),
        _row("direct", 2.0, status="infeasible"),
        _row("direct", 0.6, build_time_s=0.07),
    ]
    hierarchical, direct = summarise(rows)
    assert hierarchical["optimal"] == "3/3" and direct["optimal"] == "2/3"
    assert hierarchical["median_cpu_s"] == pytest.approx(0.3) and hierarchical["max_cpu_s"] == pytest.approx(0.4)
    assert direct["total_cpu_s"] == pytest.approx(3.6)
    assert direct["median_vs_hierarchical"] == pytest.approx(1.0 / 0.3)
    assert direct["total_vs_hierarchical"] == pytest.approx(3.6 / 0.9)
    assert hierarchical["total_vs_hierarchical"] == pytest.approx(1.0)
    assert hierarchical["max_build_s"] == 0.05 and direct["max_build_s"] == 0.07
