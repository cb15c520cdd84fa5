"""What an importer returns and what it raises."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from planner_core.errors import InvalidBuildingError


@dataclass(frozen=True)
class ImportedBuilding:
    """An ``agv-building/1`` document (plain JSON data) and the importer's warnings."""

    document: dict[str, Any]
    warnings: list[str] = field(default_factory=list)


class MapImportError(InvalidBuildingError):
    """A source map the importer refuses; the message names the file, the level and the element.

    ``file`` is the source file's name as the caller gave it, ``level`` the level's name in the
    source (None for the whole file) and ``element`` the offending element (a lift, a place, ...).
    """

    def __init__(self, message: str, *, file: str, level: str | None = None, element: str | None = None) -> None:
        where = ", ".join(part for part in (file, f"level '{level}'" if level is not None else None, element) if part)
        super().__init__(f"{where}: {message}", subject=element or level or file)
        self.file = file
        self.level = level
        self.element = element
