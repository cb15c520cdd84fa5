"""Reading the YAML of map files: plain data only, no aliases, YAML 1.2 numbers.

Both importers read YAML (JSON is YAML too) with PyYAML's safe loader, built on libyaml when it
is there. Two departures from PyYAML's defaults, because the files come from clients:

- Aliases are refused: a few hundred bytes of nested aliases expand to gigabytes (a "billion
  laughs"), and no Open-RMF or ROS tool writes them. The events are scanned first (libyaml, fast).
- Numbers are read as YAML 1.2 and yaml-cpp (ROS's parser) read them: ``5e-2`` is a float, where
  PyYAML's YAML 1.1 rules make it a string.
"""

from __future__ import annotations

import math
import re
import reprlib
from typing import Any

import yaml

from planner_core.importers.result import MapImportError

_BASE_LOADER: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
# Short renderings of client values in messages: a message must not echo a megabyte back.
_SHORT = reprlib.Repr()
_SHORT.maxstring = _SHORT.maxother = 60
_SHORT.maxlist = _SHORT.maxdict = 4


class _Loader(_BASE_LOADER):  # type: ignore[misc, valid-type]
    """The safe loader with YAML 1.2 floats (an exponent without a dot, ``1e3``)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def finite_number(value: Any) -> float | None:
    """A YAML or JSON number that is finite (not a boolean, which YAML also reads as 0 and 1), as a float; else None."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return None
    return float(value)


def short(value: Any) -> str:
    """A client value as a message may show it (at most about 60 characters)."""
    return _SHORT.repr(value)


def load_yaml(text: str | bytes, *, file: str, level: str | None = None) -> Any:
    """The document's plain data; :class:`MapImportError` naming the file (and line) when it is malformed or uses aliases."""
    try:
        for event in yaml.parse(text, Loader=_BASE_LOADER):
            if isinstance(event, yaml.AliasEvent):
                mark = event.start_mark
                raise MapImportError(f"YAML aliases are not accepted (line {mark.line + 1})", file=file, level=level)
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise MapImportError(f"malformed YAML{where}: {getattr(error, 'problem', None) or error}", file=file, level=level) from error
