"""The 19 HSP-5990TG position servos: speed- and torque-limited tracking, current draw."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from emulator.joints import LIMITS_DEG, MOTOR_NAMES

_LOW, _HIGH = LIMITS_DEG[:, 0].tolist(), LIMITS_DEG[:, 1].tolist()


@dataclass(frozen=True)
class ServoSpec:
    """One servo type's numbers (HSP-5990TG at 5 V)."""

    #: No-load speed: about 0.1 s per 60 degrees.
    speed_deg_s: float = 600.0
    stall_torque_Nm: float = 2.9
    #: Current at stall torque (above the no-load draw).
    stall_current_A: float = 0.5
    #: Current when turning at full speed without load.
    no_load_current_A: float = 0.25
    #: Position loop: commanded speed = gain · error, before the speed limit.
    gain_per_s: float = 50.0
    #: The gear train holds a static load above stall torque (its friction
    #: resists back-driving); a load above this back-drives it.
    holding_torque_Nm: float = 4.0
    #: Back-drive speed per N·m of load above the holding torque (at most the
    #: no-load speed; small enough that a servo pushed by a stiff contact settles
    #: within a physics substep instead of chattering).
    backdrive_deg_s_per_Nm: float = 40.0


class Servos:
    """The 19 servos in MOTOR_NAMES order; angles in degrees.

    Each servo turns towards its target at ``gain · error``, limited to the
    no-load speed reduced linearly by the torque it works against (zero at
    stall torque); a load above the holding torque back-drives it. A
    stuck servo stays where it is and draws stall current.

    The state is kept as lists of floats (`angles`, `velocities`), stepped one
    servo at a time: on 19 values numpy's per-call cost is most of the work.
    Each operation is the IEEE operation, in the order, of the array form this
    replaced (ties of np.minimum / np.maximum go to the second operand, as in
    the conditional expressions), so the results are the same bit for bit.
    """

    def __init__(self, initial_deg: np.ndarray, spec: ServoSpec = ServoSpec()) -> None:
        self.spec = spec
        start = np.clip(np.asarray(initial_deg, dtype=np.float64), LIMITS_DEG[:, 0], LIMITS_DEG[:, 1])
        self.angles: list[float] = start.tolist()
        self.velocities: list[float] = [0.0] * len(MOTOR_NAMES)
        self._targets: list[float] = list(self.angles)
        self._stuck = [False] * len(MOTOR_NAMES)
        #: Each servo's no-load current at its present speed (the speed's part of current_A).
        self._speed_current = [0.0] * len(MOTOR_NAMES)

    @property
    def angle_deg(self) -> np.ndarray:
        """Actual angles (19,) float64 degrees (a copy)."""
        return np.array(self.angles)

    @property
    def velocity_deg_s(self) -> np.ndarray:
        """Angular speeds (19,) float64 degrees per second (a copy)."""
        return np.array(self.velocities)

    @property
    def target_deg(self) -> np.ndarray:
        """Targets (19,) float64 degrees, clipped to the joint limits (a copy)."""
        return np.array(self._targets)

    @property
    def stuck(self) -> np.ndarray:
        """Which servos are stuck, (19,) bool (a copy)."""
        return np.array(self._stuck)

    def set_targets(self, angles_deg: np.ndarray | list[float]) -> None:
        """Targets (19,) float degrees, clipped to the joint limits."""
        angles = np.asarray(angles_deg, dtype=np.float64)
        values = angles.tolist()
        if angles.shape != (len(MOTOR_NAMES),) or not all(map(math.isfinite, values)):
            raise ValueError(f"servo targets must be 19 finite angles in degrees, got shape {angles.shape}")
        # np.clip's maximum, then minimum (finite values: a tie is the same float either way).
        clipped = [a if a > low else low for a, low in zip(values, _LOW)]
        self._targets = [a if a < high else high for a, high in zip(clipped, _HIGH)]

    def stick(self, index: int) -> None:
        """Freeze servo `index` at its present angle."""
        self._stuck[index] = True

    def step(self, dt: float, torque_Nm: list[float] | np.ndarray) -> None:
        """Advance by dt seconds; torque_Nm (19,) is the torque each servo last exerted."""
        spec = self.spec
        gain, top, stall, hold = spec.gain_per_s, spec.speed_deg_s, spec.stall_torque_Nm, spec.holding_torque_Nm
        torque = torque_Nm.tolist() if isinstance(torque_Nm, np.ndarray) else torque_Nm
        no_load_a, backdrive_per_nm = spec.no_load_current_A, spec.backdrive_deg_s_per_Nm
        velocities, angles, speed_a = [], [], []
        for target, angle, t, stuck, low, high in zip(self._targets, self.angles, torque, self._stuck, _LOW, _HIGH):
            wanted = gain * (target - angle)
            # Torque helping the motion does not slow the servo; torque against it does.
            sign_t = (t > 0) - (t < 0)
            size = abs(t)
            against = size if (wanted > 0) - (wanted < 0) == sign_t else 0.0
            share = 1.0 - against / stall
            share = share if share > 0.05 else 0.05
            limit = top * (share if share < 1.0 else 1.0)
            velocity = wanted if wanted > -limit else -limit
            velocity = velocity if velocity < limit else limit
            # A load beyond the holding torque turns the joint the load's way.
            overload = size - hold
            if overload > 0:
                backdrive = backdrive_per_nm * overload
                velocity = -float(sign_t) * (backdrive if backdrive < top else top)
            if stuck:
                velocity = 0.0
            velocities.append(velocity)
            speed_a.append(no_load_a * abs(velocity) / top)
            angle = angle + velocity * dt
            angle = angle if angle > low else low
            angles.append(angle if angle < high else high)
        self.velocities, self.angles, self._speed_current = velocities, angles, speed_a

    def current_A(self, torque_Nm: np.ndarray | list[float]) -> np.ndarray:
        """Current (19,) float A each servo draws at torque_Nm (19,) and its present speed."""
        return np.array(self._currents(torque_Nm))

    def total_current_A(self, torque_Nm: np.ndarray | list[float]) -> float:
        """The 19 servos' current_A summed as numpy sums 19 float64 values (8 pairwise lanes, then the
        rest), so the total is the same bit for bit as current_A(...).sum()."""
        a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, a15, a16, a17, a18 = \
            self._currents(torque_Nm)
        total = (((a0 + a8) + (a1 + a9)) + ((a2 + a10) + (a3 + a11))) \
            + (((a4 + a12) + (a5 + a13)) + ((a6 + a14) + (a7 + a15)))
        return ((total + a16) + a17) + a18

    def _currents(self, torque_Nm: np.ndarray | list[float]) -> list[float]:
        stall, stall_a = self.spec.stall_torque_Nm, self.spec.stall_current_A
        torque = torque_Nm.tolist() if isinstance(torque_Nm, np.ndarray) else torque_Nm
        # load = min(|t| / stall, 1), 1 when stuck (np.minimum's NaN stays NaN), plus the speed's part.
        return [stall_a * (1.0 if stuck or (load := abs(t) / stall) > 1.0 else load) + speed
                for t, stuck, speed in zip(torque, self._stuck, self._speed_current, strict=True)]
