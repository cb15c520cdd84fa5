"""The repository stands alone: a clone with nothing beside it has every file its tests and docs use."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# Not the project's own files: environments, caches, outputs of runs.
SKIPPED_DIRS = {".git", ".venv", "var", "bench-out", "__pycache__", ".pytest_cache", ".ruff_cache", ".hypothesis", "build", "dist"}
TEXT_SUFFIXES = {".py", ".md", ".toml", ".json", ".yaml", ".yml", ".txt", ".cfg", ".ini", ".html", ".js", ".css", ""}
# A path out of the repository into the workplace folder that lies beside it where it was written.
OUTSIDE = re.compile(r"\.\./" + "shared" + r"\b|\b" + "shared" + r"/(seed|benchmarks|DESIGN\.md|STYLE\.md)\b")


def repository_files() -> list[Path]:
    files = []
    for path in REPO.rglob("*"):
        if any(part in SKIPPED_DIRS or part.endswith(".egg-info") for part in path.relative_to(REPO).parts):
            continue
        if path.is_file() and path.suffix in TEXT_SUFFIXES:
            files.append(path)
    return files


def test_no_file_refers_to_the_folder_beside_the_repository():
    offending = []
    for path in repository_files():
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        offending += [f"{path.relative_to(REPO)}:{number}" for number, line in enumerate(text.splitlines(), 1) if OUTSIDE.search(line)]
    assert offending == []


def test_the_scan_sees_the_repository():
    names = {path.relative_to(REPO).as_posix() for path in repository_files()}
    assert {"README.md", "pyproject.toml", "planner_core/__init__.py", ".ci/run"} <= names
