"""What zstd chunks save and cost: a real capture re-recorded with and without compression.

1. Size: every message of CAPTURE (topics, schemas, log times as recorded) is
   written again through ``amos.capture.Recorder`` with zstd chunks and with
   plain ones (and, with ``--before DIR``, through an older source tree's
   Recorder with its defaults); file bytes, bytes per control step, and each
   topic's share of the message bytes.
2. Recording cost per step: CPU seconds of the recording child process
   (caller and writer thread, compression included) divided by the capture's
   steps; the writes go as fast as the recorder takes them.
3. The loop: ``amos run`` in lockstep against the emulator (no camera) with a
   zstd and a plain recorder, alternating; wall ms per control step.

    git archive 83f6de5 amos | tar -x -C /tmp/before   # the recorder before zstd chunks
    .venv/bin/python benchmarks/capture_compression.py runs/fig12a-*/capture.mcap --before /tmp/before \
        --repeats 3 --seconds 20
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import statistics
import sys
import tempfile
import time
from pathlib import Path

from amos.capture import Recorder, read_capture

sys.path.insert(0, str(Path(__file__).resolve().parent))
from runtime_capture_cost import emulator  # noqa: E402


_CHILD = """
import json, sys, time
from amos.capture import Recorder
dump, out, compress = sys.argv[1], sys.argv[2], sys.argv[3]
d = json.load(open(dump))
kwargs = {} if compress == "default" else {"compress": compress == "zstd"}
cpu, wall = time.process_time(), time.perf_counter()
with Recorder(out, d["meta"], **kwargs) as rec:
    for topic, (name, schema) in d["schemas"].items():
        rec.register(topic, name, schema)
    for topic, t_ns, message in d["messages"]:
        rec.write(topic, message, t_ns)
print(json.dumps({"cpu_s": time.process_time() - cpu, "wall_s": time.perf_counter() - wall, "chunks": rec.stats.chunks}))
"""


def rerecord(dump: Path, out: Path, variant: str, pythonpath: str) -> dict[str, float]:
    """Record the dumped messages again in a child process (its own CPU clock) with one variant."""
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(dump), str(out), variant], capture_output=True,
                          text=True, check=True, cwd=out.parent,  # not this tree: -c imports from the cwd first
                          env=os.environ | {"PYTHONPATH": pythonpath})
    return json.loads(proc.stdout) | {"bytes": out.stat().st_size}


def sizes(capture_path: Path, repeats: int, before: Path | None) -> dict:
    capture = read_capture(capture_path)
    steps = len(capture.topic("/control/commands"))
    shares: dict[str, int] = {}
    for m in capture.messages:
        shares[m.topic] = shares.get(m.topic, 0) + len(json.dumps(m.message, separators=(",", ":")))
    total = sum(shares.values())
    out: dict = {"capture": str(capture_path), "steps": steps, "messages": len(capture.messages),
                 "topic_share": {k: round(v / total, 3) for k, v in sorted(shares.items(), key=lambda kv: -kv[1])}}
    here = str(Path(__file__).resolve().parents[1])
    variants = {"plain": ("plain", here), "zstd": ("zstd", here)}
    if before is not None:  # an older source tree: its Recorder's defaults
        variants = {"before": ("default", str(before)), **variants}
    runs: dict[str, list[dict]] = {k: [] for k in variants}
    with tempfile.TemporaryDirectory() as tmp:
        dump = Path(tmp) / "messages.json"
        dump.write_text(json.dumps({
            "meta": {k: v for record in capture.metadata.values() for k, v in record.items()},
            "schemas": {t: [n, s] for t, (n, s) in capture.schemas.items()},
            "messages": [[m.topic, m.log_time_ns, m.message] for m in capture.messages]}))
        for i in range(repeats):  # alternating, so a busy machine slows every variant alike
            for name, (variant, pythonpath) in variants.items():
                runs[name].append(rerecord(dump, Path(tmp) / f"{name}{i}.mcap", variant, pythonpath))
    for name, rs in runs.items():
        out[name] = {"bytes": rs[0]["bytes"], "bytes_per_step": round(rs[0]["bytes"] / steps, 1),
                     "chunks": rs[0]["chunks"],
                     "cpu_us_per_step": round(statistics.median(r["cpu_s"] for r in rs) / steps * 1e6, 1),
                     "wall_us_per_step": round(statistics.median(r["wall_s"] for r in rs) / steps * 1e6, 1)}
    out["size_ratio_plain_to_zstd"] = round(out["plain"]["bytes"] / out["zstd"]["bytes"], 2)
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
    parser.add_argument("--before", type=Path, help="an older source tree to compare (e.g. git archive of main)")
    args = parser.parse_args()
    print(json.dumps({"size": sizes(args.capture, args.repeats, args.before)}), flush=True)
    print(json.dumps({"loop": loop_cost(args.seconds, args.repeats)}), flush=True)


if __name__ == "__main__":
    main()
