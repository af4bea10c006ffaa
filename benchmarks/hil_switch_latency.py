"""Gait-switch settling of the real controller, in cycles of the new gait (no emulator).

Runs amos.control.Controller, switches c at step 600, derives the stance mask
from the CTr commands and measures with hil.analysis.settle_latency.
Usage: .venv/bin/python benchmarks/hil_switch_latency.py
"""

from __future__ import annotations

import numpy as np

from amos.control import Controller, stance_mask
from hil.analysis import GaitRule, analyze, settle_latency

GAIT = {0.04: "wave", 0.06: "tetrapod", 0.19: "tripod"}

for c0 in GAIT:
    for c1 in GAIT:
        if c0 == c1:
            continue
        ctl = Controller(c=c0)
        rows = []
        for step in range(1500):
            if step == 600:
                ctl.c = c1
            rows.append(ctl.step().commands)
        a = analyze(stance_mask(np.array(rows)), GaitRule(min_run=1))
        lat = settle_latency(a.cycles, 600, GAIT[c1])
        print(f"{GAIT[c0]:>8} -> {GAIT[c1]:<8} settles {lat:.2f} cycles after the switch")
