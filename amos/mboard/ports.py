"""Which servo port each motor drives and its calibrated position bytes (reference §3)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class MotorPort:
    """One motor on the board.

    ``byte_at_minus1`` / ``byte_at_plus1`` are the calibrated position bytes sent
    for command −1 and +1; ``ctr`` marks the CTr joints whose command gets −0.1.
    """

    name: str
    port: int
    byte_at_minus1: int
    byte_at_plus1: int

    @property
    def ctr(self) -> bool:
        return self.name[0] == "C"


#: The 19 motors in the project's motor order (TR0..TL2, CR0..CL2, FR0..FL2, BJ).
MOTOR_PORTS: tuple[MotorPort, ...] = (
    MotorPort("TR0", 22, 243, 6),
    MotorPort("TR1", 26, 243, 6),
    MotorPort("TR2", 12, 243, 6),
    MotorPort("TL0", 21, 9, 243),
    MotorPort("TL1", 29, 9, 243),
    MotorPort("TL2", 11, 9, 243),
    MotorPort("CR0", 23, 6, 250),
    MotorPort("CR1", 30, 250, 6),
    MotorPort("CR2", 13, 250, 6),
    MotorPort("CL0", 19, 250, 6),
    MotorPort("CL1", 28, 6, 250),
    MotorPort("CL2", 9, 6, 250),
    MotorPort("FR0", 24, 180, 10),
    MotorPort("FR1", 25, 61, 241),
    MotorPort("FR2", 14, 60, 243),
    MotorPort("FL0", 20, 75, 245),
    MotorPort("FL1", 27, 186, 7),
    MotorPort("FL2", 10, 189, 6),
    MotorPort("BJ", 1, 250, 1),
)

#: Motor names in motor order, as the table spells them.
MOTOR_NAMES: tuple[str, ...] = tuple(p.name for p in MOTOR_PORTS)
N_MOTORS = len(MOTOR_PORTS)
#: Servo ports on the board, numbered 1..32.
N_PORTS = 32
#: Position byte sent on ports no motor uses (servo centre).
UNUSED_PORT_BYTE = 128
#: Offset added to CTr commands before clipping (the robot's calibration).
CTR_OFFSET = -0.1
