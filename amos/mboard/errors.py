"""Errors of the MBoard layer: the codec's and the serial link's."""

from __future__ import annotations

from amos.errors import AmosError


class MBoardError(AmosError):
    """Base of everything the MBoard codec and link raise."""


class ProtocolError(MBoardError):
    """Bytes or commands that do not fit the MBoard protocol (the codec's only error)."""


class LinkError(MBoardError):
    """The serial link to the board failed."""


class PortOpenError(LinkError):
    """The named port or URL could not be opened."""


class LinkTimeout(LinkError):
    """The board did not answer within the timeout (or a write did not complete)."""


class LinkClosed(LinkError):
    """The port went away: EOF, EIO, unplugged device, closed peer, or close() was called."""


class LinkSyncError(LinkError):
    """Replies kept arriving without a valid sync byte after all re-requests."""
