"""Neural locomotion controller of AMOS II: CPG, PCPG, PSN, VRN, pre-motor neurons, delays."""

from amos.control.controller import CTR_DELAY_STEPS, Controller, ControlOutput, PreMotor, Walk
from amos.control.errors import ControlError
from amos.control.joints import commands_to_degrees
from amos.control.names import (
    CONTROL_PERIOD_NS,
    CONTROL_PERIOD_S,
    LEG_NAMES,
    MOTOR_NAMES,
    leg_motor_indices,
)
from amos.control.phases import (
    lift_onsets,
    lift_phases,
    oscillation_period,
    phase_distance,
    stance_mask,
)

__all__ = [
    "CONTROL_PERIOD_NS",
    "CONTROL_PERIOD_S",
    "CTR_DELAY_STEPS",
    "ControlError",
    "ControlOutput",
    "Controller",
    "LEG_NAMES",
    "MOTOR_NAMES",
    "PreMotor",
    "Walk",
    "commands_to_degrees",
    "leg_motor_indices",
    "lift_onsets",
    "lift_phases",
    "oscillation_period",
    "phase_distance",
    "stance_mask",
]
