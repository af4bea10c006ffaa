"""The AMOS II neural locomotion controller: CPG → PCPG → PSN → VRN → pre-motor → delays → motors.

One ``Controller.step()`` is one control period (0.0372 s). Order within a
step, as in the reference: the CPG advances with the current c; each PCPG
consumes its CPG output; the PSN consumes the PSN input and both PCPG
outputs; both VRNs consume o11 and their side's input; the pre-motor neurons
read the outputs just computed; the pre-motor values are pushed into the
delay lines and each leg reads its delayed values; the joint map turns the
19 pre-motor values into commands.

CTr semantics (decided from the reference, see ``Controller``): the
falling-edge rule forces the *pre-motor* CTr value to −1, which the joint map
sends to 45°, the bottom of the CTr walking range, command 0.6. A rising
CTr command (towards 75°, command ≤ 1.0) lifts the leg; the short rise of
the PCPG triangle is the swing, its long fall the stance.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from math import tanh

import numpy as np

from amos.control.errors import ControlError
from amos.control.joints import JOINT_MAPS, MOTOR_KINDS
from amos.control.network import (
    SO2CPG,
    DelayLine,
    PhaseSwitchingNetwork,
    PostProcessor,
    VelocityRegulatingNetwork,
)

#: Control input c of a new controller: the tripod gait (the paper's c for stiff ground).
DEFAULT_C = 0.19
#: PSN input I of a new controller (1 normal; 0 swaps the PSN outputs).
DEFAULT_PSN_INPUT = 1.0
#: Backbone joint pre-motor value (constant).
BJ_PREMOTOR = -0.05
#: Delay line lengths of the reference (steps): tau and tauL.
TAU = 16
TAU_L = 48

# Per leg, in LEG_NAMES order (R0 R1 R2 L0 L1 L2): TC delay, CTr delay, FTi delay.
_TC_DELAY = (2 * TAU, TAU, 0, TAU_L + 2 * TAU, TAU_L + TAU, TAU_L)
#: CTr delay of each leg in steps (reference controller), LEG_NAMES order.
CTR_DELAY_STEPS: tuple[int, ...] = (34, 17, 0, 82, 65, 48)
_FTI_DELAY = (32, 15, 0, 80, 63, 48)
#: Middle-leg FTi gain; front/hind gains are ∓1.5·(−I_side), see Controller.
FTI_MIDDLE_GAIN = -1.2
FTI_FRONT_HIND_GAIN = 1.5
_RING = max(CTR_DELAY_STEPS + _TC_DELAY + _FTI_DELAY) + 2  # +1 for the CTr rule's previous value


class Walk(enum.Enum):
    """Walking direction; the value is the VRN inputs (I_left, I_right)."""

    FORWARD = (-1.0, -1.0)
    BACKWARD = (1.0, 1.0)
    LEFT = (1.0, -1.0)
    RIGHT = (-1.0, 1.0)
    STOP = (0.0, 0.0)

    @property
    def i_left(self) -> float:
        """Left VRN input."""
        return self.value[0]

    @property
    def i_right(self) -> float:
        """Right VRN input."""
        return self.value[1]


@dataclass(frozen=True)
class PreMotor:
    """Pre-motor neuron outputs of one step, before the delay lines."""

    TR: float
    TL: float
    CR: float
    FTi_middle: float
    FTi_front_hind: float
    BJ: float


@dataclass(frozen=True)
class ControlOutput:
    """Everything one controller step produced.

    cpg, pcpg: float64 (2,); psn: float64 (2,) = (o10, o11); commands: float64
    (19,) in MOTOR_NAMES order, each in [−1, 1]. Arrays are read-only. c and
    walk are the inputs this step used.
    """

    step: int
    cpg: np.ndarray
    pcpg: np.ndarray
    psn: np.ndarray
    premotor: PreMotor
    commands: np.ndarray
    c: float
    walk: Walk


def _frozen(values: list[float] | tuple[float, ...]) -> np.ndarray:
    arr = np.array(values, dtype=np.float64)
    arr.flags.writeable = False
    return arr


# m = gain·clip(x, lo, hi) + bias for each motor: the joint table folded into one line.
_MAP: tuple[tuple[float, float, float, float], ...] = tuple(
    (*JOINT_MAPS[k].premotor, *JOINT_MAPS[k].linear()) for k in MOTOR_KINDS
)


def _finite(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ControlError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value):
        raise ControlError(f"{name} must be finite, got {value}")
    return value


class Controller:
    """Neural locomotion controller producing 19 motor commands per step.

    c selects the gait (reference: 0.04 wave, 0.06 tetrapod, 0.19 tripod),
    walk the direction (VRN inputs), psn_input the PSN input (1 normal, 0
    swaps o10 and o11). All three may be changed between any two steps; the
    network state carries over, so gaits switch mid-walk without a reset.
    Deterministic: the same inputs give the same outputs.

    Legs (TC source and delay, CTr delay, FTi source, gain and delay) follow
    the reference's table: R2 0, R1 16/17/15, R0 32/34/32 steps, the left
    legs 48 steps later (TL instead of TR). Front/hind FTi gains are
    1.5·(−I_side) for the hind legs and −1.5·(−I_side) for the front legs;
    the middle legs' is −1.2. Delay buffers start filled with zeros.

    CTr rule and sign: when a leg's delayed CR value is lower than its value
    one step earlier, the leg's pre-motor CTr value is forced to −1 before
    the joint map, i.e. to 45°, the bottom of the CTr walking range (command
    45/75 = 0.6). Reasons: the reference's CTr pre-motor range is [−1, 0.96]
    while CR itself only spans about [−0.996, 0.956]; the range's −1 is the
    forced value, so the rule acts in the pre-motor domain. Forcing the final
    command to −1 would mean −75°, far outside the 45°..75° walking range.
    And the rule must mark the stance: CR falls during the long fall of the
    PCPG triangle, which is also when TC slowly sweeps back (the power
    stroke), so the foot is down (45°) while CR falls and lifts (towards 75°)
    while CR rises, together with the fast forward swing of TC. A lift starts
    where a leg's CTr command starts to rise (see ``lift_onsets``).
    """

    def __init__(self, c: float = DEFAULT_C, walk: Walk = Walk.FORWARD, psn_input: float = DEFAULT_PSN_INPUT) -> None:
        self.c = c
        self.walk = walk
        self.psn_input = psn_input
        self.reset()

    @property
    def c(self) -> float:
        """CPG control input (finite)."""
        return self._c

    @c.setter
    def c(self, value: float) -> None:
        self._c = _finite("c", value)

    @property
    def walk(self) -> Walk:
        """Walking direction."""
        return self._walk

    @walk.setter
    def walk(self, value: Walk) -> None:
        if not isinstance(value, Walk):
            names = ", ".join(w.name.lower() for w in Walk)
            raise ControlError(f"walk must be a Walk ({names}), got {value!r}")
        self._walk = value

    @property
    def psn_input(self) -> float:
        """PSN input I (finite; 1 normal, 0 swaps the PSN outputs)."""
        return self._psn_input

    @psn_input.setter
    def psn_input(self, value: float) -> None:
        self._psn_input = _finite("psn_input", value)

    def reset(self) -> None:
        """Restore the initial network state (CPG 0.1, all else 0); keep c, walk, psn_input."""
        self._step = 0
        self._cpg = SO2CPG()
        self._pcpg = (PostProcessor(), PostProcessor())
        self._psn = PhaseSwitchingNetwork()
        self._vrn_left = VelocityRegulatingNetwork()
        self._vrn_right = VelocityRegulatingNetwork()
        self._tr = DelayLine(_RING)
        self._tl = DelayLine(_RING)
        self._cr = DelayLine(_RING)
        self._fti_middle = DelayLine(_RING)
        self._fti_front_hind = DelayLine(_RING)

    def step(self) -> ControlOutput:
        """Advance one control period and return its outputs."""
        i_left, i_right = self._walk.value
        o0, o1 = self._cpg.step(self._c)
        p0 = self._pcpg[0].step(o0)
        p1 = self._pcpg[1].step(o1)
        o10, o11 = self._psn.step(self._psn_input, p0, p1)
        v_left = self._vrn_left.step(o11, i_left)
        v_right = self._vrn_right.step(o11, i_right)

        tr = tanh(-2.5 * v_right)
        tl = tanh(-2.5 * v_left)
        cr = tanh(5.0 * o11 - 0.5)
        fti_m = tanh(5.0 * o10 - 0.5)
        fti_fh = tanh(-5.0 * o11 - 0.5)
        self._tr.push(tr)
        self._tl.push(tl)
        self._cr.push(cr)
        self._fti_middle.push(fti_m)
        self._fti_front_hind.push(fti_fh)

        tr_line, tl_line, cr_line = self._tr, self._tl, self._cr
        fm, ffh = self._fti_middle, self._fti_front_hind
        premotor = [
            tr_line.get(_TC_DELAY[0]),
            tr_line.get(_TC_DELAY[1]),
            tr_line.get(_TC_DELAY[2]),
            tl_line.get(_TC_DELAY[3]),
            tl_line.get(_TC_DELAY[4]),
            tl_line.get(_TC_DELAY[5]),
        ]
        for d in CTR_DELAY_STEPS:
            now = cr_line.get(d)
            premotor.append(-1.0 if now < cr_line.get(d + 1) else now)
        g_right = FTI_FRONT_HIND_GAIN * -i_right
        g_left = FTI_FRONT_HIND_GAIN * -i_left
        premotor += (
            -g_right * ffh.get(_FTI_DELAY[0]),
            FTI_MIDDLE_GAIN * fm.get(_FTI_DELAY[1]),
            g_right * ffh.get(_FTI_DELAY[2]),
            -g_left * ffh.get(_FTI_DELAY[3]),
            FTI_MIDDLE_GAIN * fm.get(_FTI_DELAY[4]),
            g_left * ffh.get(_FTI_DELAY[5]),
            BJ_PREMOTOR,
        )
        commands = [
            gain * (lo if x < lo else hi if x > hi else x) + bias
            for x, (lo, hi, gain, bias) in zip(premotor, _MAP)
        ]

        out = ControlOutput(
            step=self._step,
            cpg=_frozen((o0, o1)),
            pcpg=_frozen((p0, p1)),
            psn=_frozen((o10, o11)),
            premotor=PreMotor(tr, tl, cr, fti_m, fti_fh, BJ_PREMOTOR),
            commands=_frozen(commands),
            c=self._c,
            walk=self._walk,
        )
        self._step += 1
        return out

