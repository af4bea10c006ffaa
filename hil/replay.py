"""`amos-hil replay FILE.mcap`: the bench's verdict on a recorded run, without hardware or emulator.

The scenario comes from the capture itself (its TOML text in the "amos"
metadata record, key ``scenario_toml``, as ``amos-hil run`` stores it) or from
``--scenario FILE``. The observation is rebuilt from the capture
(``observation_from_run``) and checked by the bench's own ``hil.assertions.evaluate``,
so a replay gives the live run's verdict. Exit 0 on pass, 1 on fail.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from hil.triage_data import RunData, TriageError, load_run


def scenario_of(run: RunData, override: Path | None = None) -> Any:
    """The run's Scenario: from ``override`` if given, else from the capture's metadata."""
    from hil.scenario import load_scenario, parse_scenario

    if override is not None:
        return load_scenario(override)
    text = run.scenario_text()
    if text is None:
        raise TriageError(
            f"{run.capture.path} holds no scenario (metadata 'scenario_toml'); "
            "pass the scenario file with --scenario FILE"
        )
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TriageError(f"{run.capture.path}: the stored scenario is not valid TOML: {exc}") from None
    return parse_scenario(doc, f"{run.capture.path} (stored scenario)")


def observation_from_run(run: RunData) -> Any:
    """The hil.assertions.Observation of a recorded run (truth x when the capture has it)."""
    from hil.assertions import Observation

    decisions = []
    for d in run.decisions:
        m = d.message
        if isinstance(m.get("step"), int) and isinstance(m.get("gait"), str) and isinstance(m.get("c"), (int, float)):
            decisions.append((m["step"] - run.step0, m["gait"], float(m["c"])))
    current = np.nan_to_num(run.current_A, nan=0.0)
    x_m = None
    if run.has_truth:
        x_m = np.array([float(t["x_m"]) if t and "x_m" in t else math.nan for t in run.truth])
        first = np.flatnonzero(np.isfinite(x_m))
        x_m[: first[0]] = x_m[first[0]] if first.size else 0.0
    return Observation(
        foot=run.foot,
        current_A=current,
        decisions=tuple(decisions),
        summary=dict(run.summary or {}),
        x_m=x_m,
    )


def replay(path: str | Path, scenario: Path | None = None) -> Any:
    """Re-evaluate a capture: (Scenario, Evaluation, RunData)."""
    from hil.assertions import evaluate

    run = load_run(path)
    sc = scenario_of(run, scenario)
    return sc, evaluate(sc, observation_from_run(run)), run


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("replay", help="re-run the gait analysis and assertions on a capture",
                              description=__doc__.splitlines()[0])
    p.add_argument("capture", type=Path, help="MCAP capture of a run")
    p.add_argument("--scenario", type=Path, default=None,
                   help="scenario file to check against (default: the one stored in the capture)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    sc, ev, run = replay(args.capture, args.scenario)
    result = _result(sc, ev, run)
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(_table(result))
    return 0 if ev.passed else 1


def _result(sc: Any, ev: Any, run: RunData) -> dict[str, Any]:
    cap = run.capture
    return {
        "scenario": sc.name,
        "capture": str(cap.path),
        "replay": True,
        "passed": ev.passed,
        "outcome": ev.outcome,
        "checks": [{"name": c.name, "passed": c.passed, "detail": c.detail} for c in ev.checks],
        "segments": [s.to_dict() for s in ev.segments],
        "transitions": [t.to_dict() for t in ev.transitions],
        "gait": ev.analysis.to_dict(),
        "lost": {"complete": cap.complete, "lost_bytes": cap.lost_bytes, "lost_messages": cap.lost_messages},
    }


def _table(r: dict[str, Any]) -> str:
    lines = [f"scenario {r['scenario']} (replay of {r['capture']}): {'PASS' if r['passed'] else 'FAIL'}"]
    if not r["lost"]["complete"]:
        lines.append(f"capture cut off: {r['lost']['lost_bytes']} bytes lost")
    width = max((len(c["name"]) for c in r["checks"]), default=10)
    for c in r["checks"]:
        lines.append(f"  {'ok  ' if c['passed'] else 'FAIL'}  {c['name']:<{width}}  {c['detail']}")
    return "\n".join(lines)
