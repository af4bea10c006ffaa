"""Bench speed: lockstep course wall time by phase, and the real-time loop's period and jitter.

Lockstep: each scenario runs --repeats times through hil.bench.walk.run_scenario
(emulator without wire time, the stack as its own process), the adaptive run
alone (a scenario's ``adaptive_saving_min`` fixed-gait walks are separate runs
of the same kind); reported are the whole run's wall time and its multiple of
real time (simulated s / wall s), the stack process's, the stack's own run
time (run_stack: the loop, and in real time the classifier's start; in
lockstep that starts with the process, beside its imports), the CPU seconds of the stack (with its
classifier process) and of the emulator — which do not depend on the
machine's load — and the per-classification latency. With several ``--tree``
folders (source trees, e.g. from ``git archive``) each repeat runs every
tree in turn with that tree's code, so a before/after comparison shares the
machine's load; ``--model`` gives them one terrain model. A second table gives each
scenario's and tree's median phases (the fixed costs around the stack's run).
Real time: realtime-floor.toml with the runner's SCHED_FIFO requests (stack
loop and emulator) and with normal scheduling for both: median period, p99 and max |period −
37.2 ms|, classifications per second.

Usage: .venv/bin/python benchmarks/hil_bench_speed.py [--repeats 3] [--lockstep fig12a,fault-corrupt]
           [--realtime realtime-floor] [--tree DIR ...] [--model MODEL]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import hil.bench.walk as runner
from amos.capture import read_capture
from hil.paths import DATA_ENV
from hil.bench.model import terrain_data
from hil.bench.target import EmulatorTarget
from hil.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "hil" / "scenarios"


def lockstep_run(name: str, runs: Path, model: Path | None) -> dict:
    """One adaptive run of a shipped scenario, in this process: what the table shows."""
    scenario = load_scenario(SCENARIOS / f"{name}.toml")
    r = runner.run_scenario(scenario, EmulatorTarget(model), runs_dir=runs)
    cls = [m.message["latency_ms"] for m in read_capture(r.capture).topic("/vision/classification")]
    return {"scenario": name, "sim_s": r.scenario.duration_s, "steps": r.summary["steps"], "wall_s": r.wall_s,
            "phases": r.phases, "classify_ms": statistics.median(cls) if cls else None, "passed": r.passed}


def _in_tree(tree: Path, name: str, runs: Path, model: Path | None) -> dict:
    """lockstep_run with the code of ``tree`` (its own interpreter, PYTHONPATH=tree, run from it,
    showing this tree's terrain images: ../shared/data is relative to the folder run from)."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--one", name, "--runs", str(runs)]
    cmd += ["--model", str(model)] if model else []
    done = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=tree,
                          env=dict(os.environ, PYTHONPATH=str(tree), **{DATA_ENV: str(terrain_data().resolve())}))
    return json.loads(done.stdout.strip().splitlines()[-1])


#: The phases of a walk in the order it goes through them (hil.report.result.BenchResult.phases).
PHASES = ("model_s", "emulator_start_s", "stack_process_s", "check_s")


def _phase_table(done: dict[tuple[str, str], list[dict]]) -> None:
    """Median wall seconds of each phase per scenario and tree: the stack process split into its run
    (run_stack) and its start and end (interpreter, imports, classifier process, exit); "other" is the
    walk's wall time outside the phases (run folder, emulator stop, truth read)."""
    print("\n| scenario | tree | run wall s | model s | emulator start s | stack start+end s | stack run s | "
          "check s | other s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for (name, tree), runs in done.items():
        def median(f) -> float:
            return statistics.median(f(r) for r in runs)

        def phase(key: str) -> float:
            return median(lambda r: r["phases"].get(key, 0.0))

        other = median(lambda r: r["wall_s"] - sum(r["phases"].get(k, 0.0) for k in PHASES))
        start_end = median(lambda r: r["phases"]["stack_process_s"] - r["phases"]["stack_run_s"])
        print(f"| {name} | {tree} | {median(lambda r: r['wall_s']):.2f} | {phase('model_s'):.2f} | "
              f"{phase('emulator_start_s'):.2f} | {start_end:.2f} | {phase('stack_run_s'):.2f} | "
              f"{phase('check_s'):.2f} | {other:.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--lockstep", default="fig12a,fault-corrupt")
    ap.add_argument("--realtime", default="realtime-floor")
    ap.add_argument("--tree", type=Path, action="append", default=[], help="a source tree to run (repeatable)")
    ap.add_argument("--model", type=Path, help="terrain model for every run (default: the bench's, per tree)")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--runs", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:  # a child of --tree
        print(json.dumps(lockstep_run(args.one, args.runs, args.model)))
        return
    print(f"{time.strftime('%Y-%m-%d %H:%M')}, load {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        runs = Path(tmp)
        print("\n| scenario | tree | sim s | steps | run wall s | × real time | stack process s | stack run s | "
              "stack CPU s | emulator CPU s | classify ms | passed | load |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        done: dict[tuple[str, str], list[dict]] = {}
        for name in filter(None, args.lockstep.split(",")):
            for _ in range(args.repeats):
                for tree in args.tree or [None]:
                    r = (_in_tree(tree, name, runs, args.model) if tree else lockstep_run(name, runs, args.model))
                    done.setdefault((name, tree.resolve().name if tree else "."), []).append(r)
                    ph = r["phases"]
                    cls = "-" if r["classify_ms"] is None else f"{r['classify_ms']:.2f}"
                    print(f"| {name} | {tree.resolve().name if tree else '.'} | {r['sim_s']:g} | {r['steps']} | "
                          f"{r['wall_s']:.2f} | {r['sim_s'] / r['wall_s']:.1f} | {ph['stack_process_s']:.2f} | "
                          f"{ph['stack_run_s']:.2f} | {ph['stack_cpu_s']:.2f} | "
                          f"{ph.get('emulator_cpu_s', float('nan')):.2f} | {cls} | {r['passed']} | "
                          f"{os.getloadavg()[0]:.1f} |", flush=True)
        if done:
            _phase_table(done)
        print("\n| scenario | scheduling | period median ms | jitter p99 ms | jitter max ms | overruns | "
              "classifications/s | passed | load |")
        print("|---|---|---|---|---|---|---|---|---|")
        for name in filter(None, args.realtime.split(",")):
            loop_priority, emulator_priority = runner.RT_PRIORITY, EmulatorTarget().rt_priority
            for priority in (loop_priority, 0):
                runner.RT_PRIORITY = priority
                emulator = EmulatorTarget(rt_priority=emulator_priority if priority else 0)
                for _ in range(args.repeats):
                    r = runner.run_scenario(SCENARIOS / f"{name}.toml", emulator, runs_dir=runs)
                    t = r.summary.get("timing") or {}
                    rate = r.summary.get("classifications", 0) / r.scenario.duration_s
                    sched = f"SCHED_FIFO {priority} (emulator {emulator_priority})" if priority else "normal"
                    if any("real-time priority" in w for w in r.summary.get("warnings", ())):
                        sched += " (refused)"
                    print(f"| {name} | {sched} | {t.get('period_median_ms', 0):.3f} | "
                          f"{t.get('period_p99_abs_jitter_ms', 0):.3f} | {t.get('period_max_abs_jitter_ms', 0):.2f} | "
                          f"{t.get('overruns')} | {rate:.0f} | {r.passed} | {os.getloadavg()[0]:.1f} |", flush=True)


if __name__ == "__main__":
    main()
