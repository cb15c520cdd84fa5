"""The benchmark harness behind ``agv-planner bench``: core (GVD, exit selection), ocp (floor solves),
buildings (real maps from import to trajectories), fastest (the time estimate's ranking), tpcap (the TPCAP parking cases) and paper (the paper's tables, Monte Carlo, a peer planner, figures)."""

from planner_core.bench.buildings import random_boxes_building, run_buildings_bench
from planner_core.bench.core import run_core_bench
from planner_core.bench.fastest import run_fastest_bench
from planner_core.bench.ocp import benchmark_floors, benchmark_hard_starts, benchmark_perturbed, summarise
from planner_core.bench.paper import run_paper_bench
from planner_core.bench.tpcap import run_tpcap_bench, tpcap_table_rows, write_tpcap_csv

__all__ = [
    "benchmark_floors",
    "benchmark_hard_starts",
    "benchmark_perturbed",
    "random_boxes_building",
    "run_buildings_bench",
    "run_core_bench",
    "run_fastest_bench",
    "run_paper_bench",
    "run_tpcap_bench",
    "summarise",
    "tpcap_table_rows",
    "write_tpcap_csv",
]
