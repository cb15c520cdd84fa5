"""Planners people would pick instead of ours, run on the same floor tasks (issue 5, item 5).

Each adapter takes a plain :class:`~planner_core.tasks.FloorTask` dump and returns a plain
dict, so the benchmark can ship it to a worker process like any floor solve.
"""
