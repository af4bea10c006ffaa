"""`amos mboard read|encode`: ask a board for sensor replies; show a motor frame's bytes."""

from __future__ import annotations

import argparse
import json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("mboard", help="MBoard serial protocol and link")
    sub = parser.add_subparsers(dest="mboard_command", required=True)

    read = sub.add_parser(
        "read",
        help="request sensor replies from a board (sends no motor frames, so nothing moves)",
    )
    read.add_argument("port", help="/dev/ttyUSB0, a pty path, or a pyserial URL (socket://host:port)")
    read.add_argument("--count", type=int, default=1, help="replies to read (default 1)")
    read.add_argument("--timeout", type=float, default=0.2, help="reply timeout in s (default 0.2)")
    read.add_argument("--json", action="store_true", help="print one JSON object per reply")
    read.set_defaults(func=_read)

    encode = sub.add_parser("encode", help="print the 34-byte motor frame for 19 commands as hex")
    encode.add_argument(
        "commands", type=float, nargs="+", metavar="M",
        help="19 commands in motor order TR0..BJ, or one value for all",
    )
    encode.set_defaults(func=_encode)


def _read(args: argparse.Namespace) -> int:
    from amos.capture import SensorsRecord
    from amos.mboard.link import MBoardLink

    with MBoardLink(args.port, timeout=args.timeout) as link:
        for i in range(args.count):
            r = link.read_sensors()
            # the capture's /mboard/sensors message (step: the reply's number here) plus the raw bytes
            row = SensorsRecord.of(i, r).to_message() | {"raw_hex": r.raw.tobytes().hex()}
            if args.json:
                print(json.dumps(row))
            else:
                print(" ".join(f"{k}={_text(v)}" for k, v in row.items()))
        c = link.counters
    if not args.json:
        print(f"requests={c.requests} replies={c.replies} resyncs={c.resyncs} "
              f"timeouts={c.timeouts} bytes_dropped={c.bytes_dropped}")
    return 0


#: Decimals of a sensor value in the text output (the board's 8-bit readings need no more; --json keeps all).
TEXT_DECIMALS = 3


def _text(value) -> str:
    """A reply field for people: floats to TEXT_DECIMALS decimals, lists comma-separated in brackets."""
    if isinstance(value, float):
        return f"{value:.{TEXT_DECIMALS}f}"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_text(v) for v in value) + "]"
    return str(value)


def _encode(args: argparse.Namespace) -> int:
    import numpy as np

    from amos.mboard.codec import encode_motors
    from amos.mboard.errors import ProtocolError

    values = args.commands * 19 if len(args.commands) == 1 else args.commands
    if len(values) != 19:
        raise ProtocolError(f"give 19 commands (or one for all), got {len(values)}")
    print(encode_motors(np.array(values)).hex())
    return 0
