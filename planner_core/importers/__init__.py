"""Importers of real building maps into ``agv-building/1``: Open-RMF building maps and ROS map_server grids.

Each importer reads its source format and returns an :class:`ImportedBuilding`: the document (a
plain dict that :class:`planner_core.Scenario` validates) and warnings naming what the planner
cannot use. A source it refuses raises :class:`MapImportError`, naming the file, level and element.
"""
