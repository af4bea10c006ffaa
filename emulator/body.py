"""The robot's body: a planar (sagittal) model of the torso and six legs.

The torso is one rigid pymunk body (its belly collides with the ground). The
legs are massless: each foot sits where its three servo angles put it
(forward kinematics of TC swing, CTr lift, FTi extension, projected onto the
sagittal plane; the tibia hangs about vertically in stance, so FTi changes
reach sideways, out of the plane, and hardly the foot's height). Every
substep pymunk finds where each round foot touches the ground's segments
(emulator.terrain.Ground.feet_under), and an explicit contact model
(emulator.contact) gives the forces there:

- normal: a stiff foot pad (FOOT_STIFFNESS_N_M, a few mm under the robot's
  weight) with damping, so a foot is loaded while it is pressed down and
  leaves the ground as soon as its CTr lifts it by that much;
- ground yield: where the GroundModel is not rigid the ground under a loaded
  foot sinks plastically (it does not spring back, so it does not delay the
  lift-off), deeper under more load and the more the foot slips;
- tangential: stick–slip, a spring to the foot's anchor on the ground (the
  leg's compliance along the stroke, so stance legs whose sweeps disagree
  share the load and the body walks at about the mean of their strokes),
  limited by Coulomb friction; yielding soil moves the anchor back while the
  foot pushes; on granular ground (sand, gravel) a fast sweep loosens the
  footprint (and, repeated, the bed under the robot): it flows back with the
  foot and loses friction;
- drag: stems, and soil ploughed by a foot below the undisturbed surface.

The foot forces act on the torso at the feet, and on the servos through the
legs' Jacobians; the current is the servos' draw at those torques and speeds
plus an idle draw. Left and right legs share the plane and never touch each
other or the torso.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np
import pymunk

from emulator.contact import PLUNGER_N, FeetContacts
from emulator.course import Course
from emulator.errors import EmulatorError
from emulator.joints import LEG_NAMES, MOTOR_NAMES, leg_motor_indices
from emulator.servo import Servos, ServoSpec
from emulator.terrain import ROBOT_FILTER, Ground

#: Control period of the board (s): one lockstep step.
CONTROL_PERIOD_S = 0.0372
#: Longest physics substep (s).
MAX_SUBSTEP_S = CONTROL_PERIOD_S / 6
SUPPLY_V = 5.0
#: Draw of the board, sensors and idling servos (A).
IDLE_CURRENT_A = 1.0
#: The current sensor (Zap 25 byte) encodes about -67..+67 A; stay inside.
MAX_CURRENT_A = 60.0
GRAVITY = 9.81

TORSO_MASS_KG = 4.4
LEG_MASS_KG = 0.1
#: The legs' mass rides with the torso (the legs themselves are massless).
TOTAL_MASS_KG = TORSO_MASS_KG + 6 * LEG_MASS_KG
TORSO_LENGTH_M = 0.36
TORSO_HEIGHT_M = 0.06
FOOT_RADIUS_M = 0.012
#: Leg segments: coxa, femur, tibia (m).
COXA_M, FEMUR_M, TIBIA_M = 0.04, 0.12, 0.12
#: Femur elevation above horizontal at CTr = 45°.
FEMUR_STANCE_RAD = math.radians(10.0)
#: Knee: the tibia bends from the femur line by (−FTi − KNEE_OFFSET_DEG); at
#: FTi = −125° (mid walking range) and CTr 37.5..45° the tibia hangs within a
#: few degrees of vertical.
KNEE_OFFSET_DEG = 30.0
#: TC joint positions on the torso (body frame, m), in LEG_NAMES order.
HIP_X_M = np.array([0.12, 0.0, -0.12, 0.12, 0.0, -0.12])
HIP_Z_M = -TORSO_HEIGHT_M / 2
#: Pose before the first command (degrees, MOTOR_NAMES order): standing, mid stroke.
STANDING_DEG = np.array(
    [25.0, -5.0, -35.0] * 2 + [45.0] * 6 + [-125.0] * 6 + [0.0]
)
SPEED_WINDOW_S = 1.0
#: Robot.ground_profile's default reach either side of the body (legs reach about ±0.25 m).
DRAWN_GROUND_HALF_WIDTH_M = 0.4
#: A foot is on the ground when its normal force exceeds this (N, half the
#: plunger's travel) for most of a step.
ON_GROUND_N = PLUNGER_N / 2

_LEG_JOINT_TUPLES = tuple(leg_motor_indices(leg) for leg in LEG_NAMES)
_HIP_X = tuple(HIP_X_M.tolist())
_CTR_ZERO_RAD = math.radians(45.0)
_KNEE_OFFSET_RAD = math.radians(KNEE_OFFSET_DEG)


class BodyError(EmulatorError):
    """Misuse of the body model (bad targets, time step or servo index)."""


@dataclass(frozen=True)
class BodyState:
    """The body's state after a step.

    foot_force_N (6,) float64 (ground force on each foot, averaged over the
    step), foot_on_ground (6,) bool and sinkage_m (6,) float64 are in
    LEG_NAMES order; joint_deg (19,) float64 holds the servos' actual angles
    in MOTOR_NAMES order.
    """

    t_s: float
    x_m: float
    z_m: float
    pitch_deg: float
    speed_m_s: float
    foot_force_N: np.ndarray
    foot_on_ground: np.ndarray
    joint_deg: np.ndarray
    current_A: float
    energy_J: float
    terrain: str
    group: str
    sinkage_m: np.ndarray


def leg_kinematics(joint_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Feet positions and Jacobians from the 19 joint angles (degrees).

    Returns feet (6, 2) float64 (x forward, z up, body frame, m; the foot
    centre) and jacobians (6, 2, 3) float64: d(x, z)/d(TC, CTr, FTi) per radian.
    """
    legs = _legs(np.asarray(joint_deg, dtype=np.float64).tolist())
    feet = np.array([leg[:2] for leg in legs])
    jac = np.array([[leg[2:5], (0.0, *leg[5:7])] for leg in legs])
    return feet, jac


def leg_points_world(state: BodyState) -> list[list[tuple[float, float]]]:
    """leg_points of a state in the course frame (x from the start, z up, m): 6 legs × 4 (x, z) points."""
    return _to_world(state, _leg_points(state.joint_deg))


def _to_world(state: BodyState, points: list[tuple[tuple[float, float], ...]]) -> list[list[tuple[float, float]]]:
    pitch = math.radians(state.pitch_deg)
    c, s = math.cos(pitch), math.sin(pitch)
    x, z = state.x_m, state.z_m
    return [[(x + c * px - s * pz, z + s * px + c * pz) for px, pz in leg] for leg in points]


def leg_points(joint_deg: np.ndarray) -> np.ndarray:
    """Each leg's joints in the sagittal plane, (6, 4, 2) float64 (x forward, z up, body frame, m).

    Per leg (LEG_NAMES order): the TC joint on the torso, the CTr joint (the
    coxa's end), the FTi joint (knee) and the foot centre.
    """
    return np.array(_leg_points(joint_deg))


def _leg_points(joint_deg: np.ndarray) -> list[tuple[tuple[float, float], ...]]:
    return _points_of(_legs(np.asarray(joint_deg, dtype=np.float64).tolist()))


def _points_of(legs: list[tuple[float, ...]]) -> list[tuple[tuple[float, float], ...]]:
    return [((hip_x, HIP_Z_M), (leg[7], HIP_Z_M), (leg[8], leg[9]), (leg[0], leg[1])) for hip_x, leg in zip(_HIP_X, legs)]


def _legs(joint_deg: list[float]) -> list[tuple[float, ...]]:
    """The six legs' geometry (LEG_NAMES order) from the 19 joint angles (degrees).

    Per leg: foot centre x, z (body frame, m); the Jacobian's d(x)/d(TC, CTr,
    FTi) and d(z)/d(CTr, FTi) per radian (d(z)/d(TC) is 0); the CTr joint's x;
    the knee's x, z. Scalar floats: on six legs numpy's per-call cost is most
    of the work, and the operations and their order are those of the array
    form this replaced, so the results are the same bit for bit.
    """
    legs = []
    for hip_x, (tc, ctr, fti) in zip(_HIP_X, _LEG_JOINT_TUPLES):
        alpha = math.radians(joint_deg[tc])
        eps = math.radians(joint_deg[ctr]) - _CTR_ZERO_RAD + FEMUR_STANCE_RAD
        delta = -math.radians(joint_deg[fti]) - _KNEE_OFFSET_RAD  # knee deflection of the tibia from the femur
        tib = delta - eps  # tibia angle below horizontal
        ce, se, ct, st = math.cos(eps), math.sin(eps), math.cos(tib), math.sin(tib)
        knee_r = COXA_M + FEMUR_M * ce
        r = knee_r + TIBIA_M * ct
        h = -FEMUR_M * se + TIBIA_M * st
        sa, ca = math.sin(alpha), math.cos(alpha)
        legs.append((hip_x + r * sa, HIP_Z_M - h,
                     r * ca, sa * h, -sa * (-TIBIA_M * st), -(-FEMUR_M * ce - TIBIA_M * ct), -(TIBIA_M * ct),
                     hip_x + COXA_M * sa, hip_x + knee_r * sa, HIP_Z_M + FEMUR_M * se))
    return legs


class Robot:
    """The AMOS II body walking on a course; see the module docstring."""

    def __init__(self, course: Course, seed: int = 0, servo_spec: ServoSpec = ServoSpec()) -> None:
        self.course = course
        self._servos = Servos(STANDING_DEG, servo_spec)
        self._space = pymunk.Space()
        self._space.gravity = (0.0, -GRAVITY)
        self._ground = Ground(self._space, course, seed)
        self._ground.ensure(-1.0, 2.0)

        feet, _ = leg_kinematics(self._servos.angle_deg)
        heights = self._ground.surface_under(feet[:, 0], np.zeros(6), FOOT_RADIUS_M)
        stand_z = float(np.max(heights - feet[:, 1])) + FOOT_RADIUS_M + 0.001
        moment = pymunk.moment_for_box(TOTAL_MASS_KG, (TORSO_LENGTH_M, TORSO_HEIGHT_M)) \
            + 6 * LEG_MASS_KG * float(np.mean(HIP_X_M ** 2) + 0.15 ** 2)
        torso = pymunk.Body(TOTAL_MASS_KG, moment)
        torso.position = (0.0, stand_z)
        belly = pymunk.Poly.create_box(torso, (TORSO_LENGTH_M, TORSO_HEIGHT_M))
        belly.friction = 0.5
        belly.filter = ROBOT_FILTER
        self._space.add(torso, belly)
        self._torso = torso
        self._x0 = torso.position.x
        # Chipmunk's C API through pymunk's cffi bindings (pymunk.cp) for what every substep reads
        # and writes: the same calls pymunk's properties and Space.step make, without their
        # Vec2d objects, argument checks and bookkeeping (no shapes are added or removed during
        # a step, and no callbacks are set), which were most of the cost.
        self._cp_torso = torso._body
        self._cp_space = self._space._space
        # The substep's matmul: one buffer for the 12 rows (feet, strokes) and the rotation, and the product.
        self._matmul_in = np.empty(28)
        self._rows, self._rotation = self._matmul_in[:24].reshape(12, 2), self._matmul_in[24:].reshape(2, 2)
        self._world = np.empty((12, 2))

        self._torque = [0.0] * len(MOTOR_NAMES)
        self._feet = FeetContacts(FOOT_RADIUS_M, TOTAL_MASS_KG * GRAVITY)
        self._load = [0.0] * 6  # normal force per foot, last substep
        self._t = 0.0
        self._energy = 0.0
        self._current = IDLE_CURRENT_A
        self._last_legs: list[tuple[float, ...]] | None = None
        self._profile: tuple[list[tuple[float, float]], list[tuple[float, float]]] | None = None
        self._history: collections.deque[tuple[float, float]] = collections.deque([(0.0, 0.0)])
        self._state = self._make_state(np.zeros(6), np.zeros(6, dtype=bool))

    # -- public API -------------------------------------------------------

    def set_targets(self, angles_deg: np.ndarray) -> None:
        """Servo targets (19,) float degrees in MOTOR_NAMES order (clipped to the joint limits)."""
        try:
            self._servos.set_targets(angles_deg)
        except ValueError as exc:
            raise BodyError(str(exc)) from None

    def stick_servo(self, motor_index: int) -> None:
        """Freeze servo `motor_index` at its present angle; it draws stall current from now on."""
        if not 0 <= motor_index < len(MOTOR_NAMES):
            raise BodyError(f"servo index must be 0..{len(MOTOR_NAMES) - 1}, got {motor_index}")
        self._servos.stick(motor_index)

    def step(self, dt: float = CONTROL_PERIOD_S) -> None:
        """Advance the physics by dt seconds, in substeps of at most MAX_SUBSTEP_S."""
        if not (math.isfinite(dt) and dt > 0):
            raise BodyError(f"time step must be a positive number of seconds, got {dt!r}")
        n = max(1, math.ceil(dt / MAX_SUBSTEP_S - 1e-9))
        sub = dt / n
        force_sum = [0.0] * 6
        touch = [0] * 6
        for _ in range(n):
            self._substep(sub)
            force_sum = [f + load for f, load in zip(force_sum, self._load)]
            touch = [k + (load > ON_GROUND_N) for k, load in zip(touch, self._load)]
        self._t += dt
        position = pymunk.cp.cpBodyGetPosition(self._cp_torso)
        x = position.x - self._x0
        self._history.append((self._t, x))
        while len(self._history) > 2 and self._t - self._history[1][0] >= SPEED_WINDOW_S:
            self._history.popleft()
        self._ground.ensure(position.x - 1.0, position.x + 1.0)
        self._state = self._make_state(np.array(force_sum) / n, np.array(touch) > n // 2)

    @property
    def state(self) -> BodyState:
        return self._state

    def leg_points_world(self) -> list[list[tuple[float, float]]]:
        """leg_points_world(self.state), from the legs of the last substep (the state's joint angles)."""
        if self._last_legs is None:
            return leg_points_world(self._state)
        return _to_world(self._state, _points_of(self._last_legs))

    def ground_profile(self, half_width_m: float = DRAWN_GROUND_HALF_WIDTH_M) -> list[tuple[float, float]]:
        """The ground line (x, z) m around the body, x from the course start (see Ground.profile; do
        not change the list)."""
        x = self._state.x_m
        corners = self._ground.profile(x + self._x0 - half_width_m, x + self._x0 + half_width_m)
        if self._profile is None or self._profile[0] is not corners:  # the ground's kept answer: the same line
            self._profile = (corners, [(gx - self._x0, gz) for gx, gz in corners])
        return self._profile[1]

    # -- physics ----------------------------------------------------------

    def _substep(self, dt: float) -> None:
        servos = self._servos
        servos.step(dt, self._torque)
        legs = self._last_legs = _legs(servos.angles)
        qdot = [math.radians(v) for v in servos.velocities]
        # The feet's offsets from the torso centre, then each foot's velocity relative to the torso
        # (body frame), as (x, z) pairs in flat lists; and the TC sweep's part of it (body x).
        feet, strokes, push = [], [], []
        for (x_b, z_b, j00, j01, j02, j11, j12, _, _, _), (tc, ctr, fti) in zip(legs, _LEG_JOINT_TUPLES):
            q0, q1, q2 = qdot[tc], qdot[ctr], qdot[fti]
            feet += (x_b, z_b)
            strokes += (j00 * q0 + j02 * q2 + j01 * q1, 0.0 * q0 + j12 * q2 + j11 * q1)
            push.append(j00 * q0)
        cp, torso = pymunk.cp, self._cp_torso
        angle = cp.cpBodyGetAngle(torso)
        c, s = math.cos(angle), math.sin(angle)
        # To the world frame: numpy's matmul of the (12, 2) C-ordered rows by the rotation, whose
        # rounding (its kernel's FMA) a Python expression does not repeat; into arrays made once.
        self._matmul_in[:] = feet + strokes + [c, s, -s, c]
        np.matmul(self._rows, self._rotation, out=self._world)
        world = self._world.T.tolist()
        arm_x, arm_z, stroke_x, stroke_z = world[0][:6], world[1][:6], world[0][6:], world[1][6:]
        position, velocity = cp.cpBodyGetPosition(torso), cp.cpBodyGetVelocity(torso)
        x, z, vx0, vz0, w = position.x, position.y, velocity.x, velocity.y, cp.cpBodyGetAngularVelocity(torso)
        px = [x + a for a in arm_x]
        pz = [z + a for a in arm_z]
        vx = [vx0 - w * az + sx for az, sx in zip(arm_z, stroke_x)]
        vz = [vz0 + w * ax + sz for ax, sz in zip(arm_x, stroke_z)]
        height, model = self._ground.feet_under(px, pz, FOOT_RADIUS_M)

        fx, fz, self._load = self._feet.advance(dt, height, model, px, pz, vx, vz, stroke_x, push)
        fx0, fx1, fx2, fx3, fx4, fx5 = fx
        fz0, fz1, fz2, fz3, fz4, fz5 = fz
        # Sums left to right: numpy's order for six float64 values.
        cp.cpBodySetForce(torso, (fx0 + fx1 + fx2 + fx3 + fx4 + fx5, fz0 + fz1 + fz2 + fz3 + fz4 + fz5))
        t0, t1, t2, t3, t4, t5 = [ax * f_z - az * f_x for ax, az, f_x, f_z in zip(arm_x, arm_z, fx, fz)]
        cp.cpBodySetTorque(torso, t0 + t1 + t2 + t3 + t4 + t5)
        # The legs hold the feet against the ground forces: torque = Jᵀ · (−F) in the body frame.
        torque = [0.0] * len(MOTOR_NAMES)
        for (_, _, j00, j01, j02, j11, j12, _, _, _), joints, f_x, f_z in zip(legs, _LEG_JOINT_TUPLES, fx, fz):
            b0, b1 = -(c * f_x + s * f_z), -(-s * f_x + c * f_z)
            torque[joints[0]], torque[joints[1]], torque[joints[2]] = (
                j00 * b0 + 0.0 * b1, j01 * b0 + j11 * b1, j02 * b0 + j12 * b1)
        self._torque = torque
        cp.cpSpaceStep(self._cp_space, dt)
        current = IDLE_CURRENT_A + servos.total_current_A(torque)
        self._current = MAX_CURRENT_A if MAX_CURRENT_A < current else current  # min(), as the builtin decides
        self._energy += self._current * SUPPLY_V * dt

    def _make_state(self, force: np.ndarray, on_ground: np.ndarray) -> BodyState:
        cp, torso = pymunk.cp, self._cp_torso
        position = cp.cpBodyGetPosition(torso)
        x = position.x - self._x0
        t0, x0 = self._history[0]
        speed = (x - x0) / (self._t - t0) if self._t > t0 else 0.0
        segment = self.course.terrain_at(x)
        return BodyState(
            t_s=self._t,
            x_m=x,
            z_m=position.y,
            pitch_deg=math.degrees(cp.cpBodyGetAngle(torso)),
            speed_m_s=speed,
            foot_force_N=force,
            foot_on_ground=on_ground,
            joint_deg=self._servos.angle_deg,
            current_A=self._current,
            energy_J=self._energy,
            terrain=segment.terrain,
            group=segment.group,
            sinkage_m=np.array(self._feet.sink),
        )

