"""Speed of the MBoard codec: encode_motors, decode_reply, ReplyDecoder.feed (µs per call).

Run: .venv/bin/python benchmarks/mboard_codec.py [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import timeit

import numpy as np

from amos.mboard import ReplyDecoder, decode_reply, encode_motors


def per_call_us(fn, number: int = 20000, repeat: int = 7) -> dict[str, float]:
    times = [t / number * 1e6 for t in timeit.repeat(fn, number=number, repeat=repeat)]
    return {"median_us": statistics.median(times), "min_us": min(times)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    commands = rng.uniform(-1, 1, 19)
    reply = bytes(rng.integers(0, 256, 32, dtype=np.uint8)) + b"\x00"
    decoder = ReplyDecoder()
    results = {
        "encode_motors": per_call_us(lambda: encode_motors(commands)),
        "decode_reply": per_call_us(lambda: decode_reply(reply)),
        "encode+decode": per_call_us(lambda: (encode_motors(commands), decode_reply(reply))),
        "ReplyDecoder.feed(33 bytes)": per_call_us(lambda: decoder.feed(reply)),
    }
    if args.json:
        print(json.dumps(results, indent=1))
    else:
        for name, r in results.items():
            print(f"{name:30s} median {r['median_us']:7.2f} µs   min {r['min_us']:7.2f} µs")


if __name__ == "__main__":
    main()
