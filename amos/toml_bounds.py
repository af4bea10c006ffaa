"""Bounds on the TOML files a user gives (gait tables; the bench's scenarios use them too), checked before parsing.

tomllib parses arrays and inline tables recursively: a file nesting a few
thousand levels deep ends in a RecursionError traceback, and a file of
gigabytes fills the memory. ``read_toml_text`` reads at most MAX_TOML_BYTES
and ``check_toml`` refuses deeper nesting than MAX_TOML_DEPTH, both with a
``TomlBoundsError`` the caller turns into its own one-line error naming the file.
"""

from __future__ import annotations

import re
from pathlib import Path

#: Largest TOML file read: the shipped scenarios and tables are a few kB.
MAX_TOML_BYTES = 1024 * 1024
#: Deepest nesting of arrays and inline tables (a table header counts as one level, ``[[x]]`` as two).
MAX_TOML_DEPTH = 32

#: Strings and comments, whose brackets do not nest anything.
_NOT_STRUCTURE = re.compile(r'"""(?:\\.|[^\\])*?"""' r"|'''.*?'''" r'|"(?:\\.|[^"\\\n])*"' r"|'[^'\n]*'" r"|#[^\n]*",
                            re.DOTALL)
_BRACKETS = re.compile(r"[\[\]{}]")


class TomlBoundsError(ValueError):
    """A TOML text beyond MAX_TOML_BYTES or MAX_TOML_DEPTH; the message says which."""


def read_toml_text(path: str | Path) -> str:
    """The UTF-8 text of ``path``, refused past MAX_TOML_BYTES; OSError and UnicodeDecodeError as ``read_text``."""
    with open(path, "rb") as stream:
        data = stream.read(MAX_TOML_BYTES + 1)
    if len(data) > MAX_TOML_BYTES:
        raise TomlBoundsError(f"larger than {MAX_TOML_BYTES} bytes: not a file of this kind")
    return data.decode("utf-8")


def toml_depth(text: str) -> int:
    """The deepest nesting of brackets and braces outside strings and comments."""
    depth = deepest = 0
    for match in _BRACKETS.finditer(_NOT_STRUCTURE.sub("", text)):
        depth += 1 if match.group() in "[{" else -1
        deepest = max(deepest, depth)
    return deepest


def check_toml(text: str) -> None:
    """TomlBoundsError when ``text`` is longer than MAX_TOML_BYTES or nests deeper than MAX_TOML_DEPTH."""
    if len(text) > MAX_TOML_BYTES:
        raise TomlBoundsError(f"larger than {MAX_TOML_BYTES} bytes: not a file of this kind")
    depth = toml_depth(text)
    if depth > MAX_TOML_DEPTH:
        raise TomlBoundsError(f"nests {depth} levels deep, more than the {MAX_TOML_DEPTH} a file of this kind needs")
