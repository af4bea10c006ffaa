"""Progress of a long measurement on a terminal: point k of n, elapsed, estimate; silent when piped."""

from __future__ import annotations

import sys
from typing import IO, Iterable, Iterator, TypeVar

T = TypeVar("T")
_FORMAT = "{desc}: point {n_fmt} of {total_fmt} [{elapsed} elapsed, {remaining} left]"


def progress(items: Iterable[T], what: str, stream: IO[str] | None = None) -> Iterator[T]:
    """Yield items, drawing a progress line on stream (default stderr) only when it is a terminal."""
    stream = sys.stderr if stream is None else stream
    items = list(items)
    if not _is_terminal(stream):
        yield from items
        return
    from tqdm import tqdm  # only on a terminal: its import is a visible part of every emulator's start-up

    bar = tqdm(items, desc=what, total=len(items), file=stream, bar_format=_FORMAT, leave=False, mininterval=0)
    try:
        yield from bar
    finally:
        bar.close()


def _is_terminal(stream: IO[str]) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False
