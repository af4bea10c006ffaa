"""Round trip over a pty: MBoardLink.exchange (motor frame + request → 33-byte reply)
and read_sensors alone, against a minimal board in a separate process.

The board here answers instantly (no emulated wire time), so this measures the
link's own cost plus the kernel's pty hand-off. Run:
.venv/bin/python benchmarks/mboard_link.py [--steps N] [--json]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import time

import numpy as np

from amos.mboard import MBoardLink

REPLY = bytes(range(1, 33)) + b"\x00"


def board(master: int) -> None:
    """Answer every 0x02 0x00 with REPLY; swallow motor frames; stop on EOF/EIO."""
    buf = bytearray()
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:
            return
        if not data:
            return
        buf += data
        while buf:
            if buf[0] == 0x01:
                if len(buf) < 34:
                    break
                del buf[:34]
            elif buf[0] == 0x02:
                if len(buf) < 2:
                    break
                del buf[:2]
                os.write(master, REPLY)
            else:
                del buf[:1]


def percentiles_us(samples: list[float]) -> dict[str, float]:
    a = np.array(samples) * 1e6
    return {"p50_us": float(np.percentile(a, 50)), "p99_us": float(np.percentile(a, 99)),
            "max_us": float(a.max()), "n": len(a)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    master, slave = os.openpty()
    proc = mp.get_context("fork").Process(target=board, args=(master,), daemon=True)
    proc.start()
    commands = np.linspace(-1, 1, 19)
    results = {}
    with MBoardLink(os.ttyname(slave), timeout=1.0) as link:
        for name, step in (("exchange", lambda: link.exchange(commands)),
                           ("read_sensors", link.read_sensors)):
            for _ in range(100):  # warm-up
                step()
            samples = []
            for _ in range(args.steps):
                t0 = time.perf_counter()
                step()
                samples.append(time.perf_counter() - t0)
            results[name] = percentiles_us(samples)
        results["counters"] = link.counters.__repr__()
    os.close(master)
    os.close(slave)
    proc.terminate()
    proc.join()
    if args.json:
        print(json.dumps(results, indent=1))
    else:
        for name in ("exchange", "read_sensors"):
            r = results[name]
            print(f"{name:14s} p50 {r['p50_us']:7.1f} µs  p99 {r['p99_us']:7.1f} µs  "
                  f"max {r['max_us']:8.1f} µs  (n={r['n']})")
        print(results["counters"])


if __name__ == "__main__":
    main()
