"""The bench's one reader of JSON-lines files (the emulator's truth and its log), with one rule for a
bad line: a last line without its newline that does not parse was cut off as the writer stopped and
is dropped; any other line that does not parse is damage, which the caller is told of."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from amos.capture.reader import json_value


def read_json_lines(path: Path) -> tuple[list[tuple[int, Any]], list[int]]:
    """(line number from 1, value) of each line that parses, and the numbers of the damaged lines.

    Raises OSError or UnicodeDecodeError when the file cannot be read.
    """
    lines = path.read_text(encoding="utf-8").split("\n")
    values: list[tuple[int, Any]] = []
    damaged: list[int] = []
    for k, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            values.append((k, json_value(line)))
        except json.JSONDecodeError:
            if k < len(lines):  # followed by a newline: not a line cut off at the end
                damaged.append(k)
    return values, damaged
