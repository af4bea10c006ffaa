"""What zstd chunks save and cost: a real capture re-recorded with and without compression.

1. Size: every message of CAPTURE (topics, schemas, log times as recorded) is
   written again through ``amos.capture.Recorder`` with zstd chunks and with
   plain ones; file bytes, bytes per control step, and each topic's share of
   the message bytes.
2. Recording cost per step: CPU seconds of the whole process (caller and
   writer thread, compression included) for that re-recording, divided by the
   capture's steps; the writes go as fast as the recorder takes them.
3. The loop: ``amos run`` in lockstep against the emulator (no camera) with a
   zstd and a plain recorder, alternating; wall ms per control step.

    .venv/bin/python benchmarks/capture_compression.py runs/fig12a-*/capture.mcap --repeats 5 --seconds 20
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from amos.capture import Recorder, read_capture

sys.path.insert(0, str(Path(__file__).resolve().parent))
from runtime_capture_cost import emulator  # noqa: E402


def rerecord(capture, path: Path, compress: bool) -> dict[str, float]:
    meta = {k: v for record in capture.metadata.values() for k, v in record.items()}
    cpu, wall = time.process_time(), time.perf_counter()
    with Recorder(path, meta, compress=compress) as rec:
        for topic, (name, schema) in capture.schemas.items():
            rec.register(topic, name, schema)
        for m in capture.messages:
            rec.write(m.topic, m.message, m.log_time_ns)
    return {"bytes": path.stat().st_size, "cpu_s": time.process_time() - cpu, "wall_s": time.perf_counter() - wall,
            "chunks": rec.stats.chunks}


def sizes(capture_path: Path, repeats: int) -> dict:
    capture = read_capture(capture_path)
    steps = len(capture.topic("/control/commands"))
    shares: dict[str, int] = {}
    for m in capture.messages:
        shares[m.topic] = shares.get(m.topic, 0) + len(json.dumps(m.message, separators=(",", ":")))
    total = sum(shares.values())
    out: dict = {"capture": str(capture_path), "original_bytes": capture_path.stat().st_size, "steps": steps,
                 "messages": len(capture.messages),
                 "topic_share": {k: round(v / total, 3) for k, v in sorted(shares.items(), key=lambda kv: -kv[1])}}
    with tempfile.TemporaryDirectory() as tmp:
        for compress in (False, True):
            runs = [rerecord(capture, Path(tmp) / f"{compress}-{i}.mcap", compress) for i in range(repeats)]
            out["zstd" if compress else "plain"] = {
                "bytes": runs[0]["bytes"], "bytes_per_step": runs[0]["bytes"] / steps, "chunks": runs[0]["chunks"],
                "cpu_us_per_step": statistics.median(r["cpu_s"] for r in runs) / steps * 1e6,
                "wall_us_per_step": statistics.median(r["wall_s"] for r in runs) / steps * 1e6,
            }
    out["size_ratio"] = out["plain"]["bytes"] / out["zstd"]["bytes"]
    return out


def loop_cost(seconds: float, repeats: int) -> dict:
    from amos.runtime import RunConfig, run_stack

    per_step: dict[str, list[float]] = {"plain": [], "zstd": []}
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        for i in range(repeats):
            for mode in per_step:
                proc, link = emulator(tmp)
                try:
                    with Recorder(tmp / f"{mode}{i}.mcap", {"scenario": "bench"}, compress=mode == "zstd") as rec:
                        s = run_stack(RunConfig(port=link, clock="lockstep", duration_s=seconds), recorder=rec)
                    per_step[mode].append(s.wall_s / s.steps * 1e3)
                finally:
                    proc.terminate()
                    proc.wait(10)
    return {"sim_seconds": seconds, "repeats": repeats,
            **{f"ms_per_step_{k}": statistics.median(v) for k, v in per_step.items()}, "all": per_step}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("capture", type=Path, help="a real capture to re-record (e.g. a fig12a bench run)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per lockstep run")
    args = parser.parse_args()
    print(json.dumps({"size": sizes(args.capture, args.repeats)}), flush=True)
    print(json.dumps({"loop": loop_cost(args.seconds, args.repeats)}), flush=True)


if __name__ == "__main__":
    main()
