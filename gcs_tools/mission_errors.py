"""The error every mission-file reader and writer raises (WPL and JSON in mission_files.py, .plan in
plan_files.py). It lives apart from both so that neither format module imports the other's internals."""
from __future__ import annotations

from quav_config import ConfigError


class MissionFileError(ConfigError):
    """A mission file (or item list) that cannot be read or written.

    source: the file; field: where (``line 4 (item 2).param1`` or ``item[2].duration``);
    line / item: the 1-based WPL line and 0-based item index when known.
    """

    def __init__(self, source: str, field: str, problem: str, *, line: int | None = None,
                 item: int | None = None):
        super().__init__(source, field, problem)
        self.line = line
        self.item = item


def item_error(source: str, i: int, problem, line: int | None = None) -> MissionFileError:
    """The error for item `i` that ``check_item`` refused with `problem` (its field and text)."""
    where = f"line {line} (item {i})" if line is not None else f"item[{i}]"
    return MissionFileError(source, f"{where}.{problem.field}", problem.text, line=line, item=i)
