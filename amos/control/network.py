"""The controller's neural modules: SO(2) CPG, CPG post-processing, PSN, VRN, delay line.

All neurons are additive tanh units, a_i(t+1) = Σ_j w_ij·tanh(a_j(t)) + Θ_i.
Inside a module every activity is computed from the previous step's outputs
and then all outputs are replaced at once; a module's input neurons see the
input of the current step. Weights are the reference's (amos2.md, section 2).
Scalar math on floats: one step of every module costs well under a microsecond.
"""

from __future__ import annotations

from math import tanh

#: SO(2) self-connection weight; the cross weights are ±(0.18 + c).
CPG_SELF_WEIGHT = 1.4
CPG_CROSS_BASE = 0.18
#: Both CPG neurons start at activity and output 0.1.
CPG_INITIAL = 0.1
#: The PCPG step neuron is +1 while the CPG output is at least this.
PCPG_THRESHOLD = 0.85
#: VRN hidden weights and bias.
VRN_A = 1.7246
VRN_B = -2.48285


class SO2CPG:
    """Two-neuron SO(2) oscillator; c (set before each step) selects the frequency."""

    __slots__ = ("o0", "o1")

    def __init__(self) -> None:
        self.o0 = CPG_INITIAL
        self.o1 = CPG_INITIAL

    def step(self, c: float) -> tuple[float, float]:
        """Advance one step and return the outputs (o0, o1), each in (−1, 1)."""
        w = CPG_CROSS_BASE + c
        o0, o1 = self.o0, self.o1
        self.o0 = tanh(CPG_SELF_WEIGHT * o0 + w * o1)
        self.o1 = tanh(CPG_SELF_WEIGHT * o1 - w * o0)
        return self.o0, self.o1


class PostProcessor:
    """PCPG for one CPG output: an asymmetric triangle (short rise, long fall) in [−1, 1].

    A step neuron is +1 while the CPG output is ≥ 0.85, else −1. The steps
    spent in each state are counted; when the state switches, the finished
    count is stored as Δup or Δdown (``delta_up``/``delta_down``) and the
    other count restarts. In the up state the output is 2·count_up/Δup − 1,
    in the down state 1 − 2·count_down/Δdown, clipped to [−1, 1], with the
    counter already including the current step (so each ramp ends exactly on
    ±1 when a phase lasts as long as the last one).

    First cycle: everything starts at 0, so Δ is 0 until a phase has been
    seen once, and the original divides by zero. The guard outputs the step
    neuron itself (+1 up, −1 down), which is what the unguarded IEEE
    expression gives after clipping (+inf → 1, −inf → −1).
    """

    __slots__ = ("state", "count_up", "count_down", "delta_up", "delta_down")

    def __init__(self) -> None:
        self.state = 0
        self.count_up = 0
        self.count_down = 0
        self.delta_up = 0
        self.delta_down = 0

    def step(self, cpg_output: float) -> float:
        """Consume this step's CPG output and return the PCPG output."""
        state = 1 if cpg_output >= PCPG_THRESHOLD else -1
        if state != self.state:
            if state == 1:
                if self.state == -1:
                    self.delta_down = self.count_down
                self.count_up = 0
            else:
                if self.state == 1:
                    self.delta_up = self.count_up
                self.count_down = 0
            self.state = state
        if state == 1:
            self.count_up += 1
            if self.delta_up == 0:
                return 1.0
            out = 2.0 * self.count_up / self.delta_up - 1.0
        else:
            self.count_down += 1
            if self.delta_down == 0:
                return -1.0
            out = 1.0 - 2.0 * self.count_down / self.delta_down
        return -1.0 if out < -1.0 else 1.0 if out > 1.0 else out


class PhaseSwitchingNetwork:
    """PSN, 12 neurons; with input I = 1 o10 follows p0 and o11 follows p1, I = 0 swaps them.

    Layers: n0, n1 (from I) and n2..n5 (from p0, p1 and o0, o1) see this
    step's inputs; n6..n9 and n10, n11 each add one step of lag.
    """

    __slots__ = ("o",)

    def __init__(self) -> None:
        self.o = [0.0] * 12

    def step(self, i: float, p0: float, p1: float) -> tuple[float, float]:
        """Consume the PSN input I and the PCPG outputs; return (o10, o11)."""
        o = self.o
        self.o = [
            tanh(-i + 1.0),
            tanh(i),
            tanh(0.5 * p0 - 5.0 * o[0]),
            tanh(0.5 * p1 - 5.0 * o[1]),
            tanh(0.5 * p1 - 5.0 * o[0]),
            tanh(0.5 * p0 - 5.0 * o[1]),
            tanh(0.5 * o[2] + 0.5),
            tanh(0.5 * o[3] + 0.5),
            tanh(0.5 * o[4] + 0.5),
            tanh(0.5 * o[5] + 0.5),
            tanh(3.0 * o[6] + 3.0 * o[7] - 1.35),
            tanh(3.0 * o[8] + 3.0 * o[9] - 1.35),
        ]
        return self.o[10], self.o[11]


class VelocityRegulatingNetwork:
    """VRN for one side: out ≈ x·y with x = tanh(1.75·o11), y = tanh(5·I_side).

    Input neurons see this step's inputs, the four hidden neurons the
    previous inputs, the output the previous hidden values: the output at t
    comes from the inputs at t − 2.
    """

    __slots__ = ("x", "y", "h1", "h2", "h3", "h4", "out")

    def __init__(self) -> None:
        self.x = self.y = 0.0
        self.h1 = self.h2 = self.h3 = self.h4 = 0.0
        self.out = 0.0

    def step(self, o11: float, i_side: float) -> float:
        """Consume the PSN output o11 and this side's input; return the VRN output."""
        self.out = tanh(0.5 * self.h1 + 0.5 * self.h2 - 0.5 * self.h3 - 0.5 * self.h4)
        ax, ay = VRN_A * self.x, VRN_A * self.y
        self.h1 = tanh(ax + ay + VRN_B)
        self.h2 = tanh(-ax - ay + VRN_B)
        self.h3 = tanh(ax - ay + VRN_B)
        self.h4 = tanh(-ax + ay + VRN_B)
        self.x = tanh(1.75 * o11)
        self.y = tanh(5.0 * i_side)
        return self.out


class DelayLine:
    """Ring buffer of a signal's recent values, starting filled with zeros.

    ``push`` the current value, then ``get(d)`` is the value pushed d steps
    ago (d = 0: the current one), for 0 ≤ d < size.
    """

    __slots__ = ("buf", "size", "head")

    def __init__(self, size: int) -> None:
        self.buf = [0.0] * size
        self.size = size
        self.head = 0

    def push(self, value: float) -> None:
        """Append this step's value, dropping the oldest."""
        self.head = (self.head + 1) % self.size
        self.buf[self.head] = value

    def get(self, delay: int) -> float:
        """The value pushed ``delay`` steps ago."""
        return self.buf[(self.head - delay) % self.size]
