"""What the live view (``amos run --live``) costs the control loop.

1. The loop's live calls for one step (neurons, commands, tx, rx, sensors)
   timed directly, µs per step: no live view, a live view with no client, a
   subscribed client that reads, and one that never reads (its messages are
   dropped, never waited for).
2. Real time against the emulator (wall-clock loop, no camera): loop period
   p50/p99 jitter and overruns with and without ``--live`` (no client),
   alternating, several repeats.

    .venv/bin/python benchmarks/runtime_live_cost.py --steps 20000 --seconds 10 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from amos.capture import TOPICS  # noqa: E402
from amos.capture.live import LiveView, parse_live_address  # noqa: E402
from amos.runtime import RunConfig, run_stack  # noqa: E402
from runtime_capture_cost import emulator  # noqa: E402
from test_live_view import FoxgloveClient  # noqa: E402

_STEP = {
    "/control/neurons": {"step": 0, "c": 0.19, "walk": "forward", "cpg": [0.1, 0.2], "pcpg": [0.3, 0.4],
                         "psn": [0.5] * 12, "premotor": {k: 0.1 for k in ("TR", "TL", "CR", "BJ")}},
    "/control/commands": {"step": 0, "c": 0.19, "commands": {f"m{i}": 0.1 * i for i in range(19)}},
    "/mboard/tx": {"step": 0, "length": 34, "hex": "ab" * 34},
    "/mboard/rx": {"step": 0, "length": 33, "hex": "cd" * 33},
    "/mboard/sensors": {"step": 0, "foot": [0.9] * 6, "ir": [0.0] * 6, "ultrasonic": [0.0] * 2,
                        "ldr": [0.5] * 2, "inclinometer": [0.0] * 2, "current_A": 1.2},
}


def _per_step_us(live: LiveView | None, steps: int) -> float:
    t0 = time.perf_counter()
    for i in range(steps):
        if live is not None:
            for topic, message in _STEP.items():
                live.write(topic, message, i)
    return (time.perf_counter() - t0) / steps * 1e6


def direct_cost(steps: int) -> dict:
    result = {"none_us": _per_step_us(None, steps)}
    with LiveView(parse_live_address("127.0.0.1:0")) as live:
        live.register_all(TOPICS)
        result["no_client_us"] = _per_step_us(live, steps)
        for mode in ("reading", "never_reading"):
            client = FoxgloveClient(f"ws://127.0.0.1:{live.address.port}")
            client.wait_for_channels(tuple(_STEP))
            client.subscribe(tuple(_STEP))
            while not live.wants("/mboard/sensors"):
                time.sleep(0.01)
            done = threading.Event()
            reader = threading.Thread(target=lambda: _drain(client, done)) if mode == "reading" else None
            if reader:
                reader.start()
            before = live.stats
            result[f"{mode}_client_us"] = _per_step_us(live, steps)
            time.sleep(0.5)
            after = live.stats
            result[f"{mode}_dropped"] = after.dropped - before.dropped
            done.set()
            if reader:
                reader.join()
            client.close()
    return result


def _drain(client: FoxgloveClient, done: threading.Event) -> None:
    while not done.is_set():
        try:
            client.receive(timeout_s=0.1)
        except TimeoutError:
            pass


def realtime_cost(seconds: float, repeats: int) -> dict:
    runs: dict[str, list[dict]] = {"off": [], "on": []}
    with tempfile.TemporaryDirectory() as name:
        for _ in range(repeats):
            for mode in ("off", "on"):
                proc, link = emulator(Path(name))
                try:
                    s = run_stack(RunConfig(port=link, clock="realtime", duration_s=seconds,
                                            live="127.0.0.1:0" if mode == "on" else None))
                    runs[mode].append(s.timing)
                finally:
                    proc.terminate()
                    proc.wait(10)
    return {mode: {key: statistics.median(t[key] for t in timings)
                   for key in ("period_median_ms", "period_p99_abs_jitter_ms",
                               "period_max_abs_jitter_ms", "overruns")}
            for mode, timings in runs.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(json.dumps({"direct": direct_cost(args.steps),
                      "realtime": realtime_cost(args.seconds, args.repeats)}, indent=2))


if __name__ == "__main__":
    main()
