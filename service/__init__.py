"""The HTTP service over ``planner_core``: routes (``api``), buildings, exit selections, jobs, the store, the CLI."""
