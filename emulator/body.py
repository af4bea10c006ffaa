"""The robot's body: a planar (sagittal) pymunk model of the torso and six legs.

The torso is one rigid body; each leg ends in a foot body (it does not roll)
held where its three servo angles put it (forward kinematics of TC swing,
CTr lift, FTi extension, projected onto the sagittal plane): a groove joint
fixes the foot's fore-aft place with a bounded force, and a damped spring
along the leg gives it vertical compliance, so stance legs share the load. Feet touch
the ground through pymunk collisions; the foot–ground handler reads each
foot's contact impulse and applies the ground model (emulator.terrain) of the
segment it touches. Left and right legs share the plane and never touch each
other or the torso.

Servo torques come from the legs' forces on the feet through their Jacobians; the
current is the servos' draw at those torques and speeds plus an idle draw.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np
import pymunk

from emulator.course import Course
from emulator.errors import EmulatorError
from emulator.joints import LEG_NAMES, MOTOR_NAMES, leg_motor_indices
from emulator.servo import Servos, ServoSpec
from emulator.terrain import GROUND_TYPE, Ground, GroundModel

#: Control period of the board (s): one lockstep step.
CONTROL_PERIOD_S = 0.0372
#: Longest physics substep (s).
MAX_SUBSTEP_S = CONTROL_PERIOD_S / 8
SUPPLY_V = 5.0
#: Draw of the board, sensors and idling servos (A).
IDLE_CURRENT_A = 1.0
#: The current sensor (Zap 25 byte) encodes about -67..+67 A; stay inside.
MAX_CURRENT_A = 60.0
GRAVITY = 9.81

TORSO_MASS_KG = 4.4
FOOT_MASS_KG = 0.1
TOTAL_MASS_KG = TORSO_MASS_KG + 6 * FOOT_MASS_KG
TORSO_LENGTH_M = 0.36
TORSO_HEIGHT_M = 0.06
FOOT_RADIUS_M = 0.012
#: Leg segments: coxa, femur, tibia (m).
COXA_M, FEMUR_M, TIBIA_M = 0.04, 0.12, 0.12
#: Femur elevation above horizontal at CTr = 45° (the stance angle).
FEMUR_STANCE_RAD = math.radians(10.0)
#: Knee: the tibia bends from the femur line by (−FTi − KNEE_OFFSET_DEG).
KNEE_OFFSET_DEG = 65.0
#: Largest fore-aft force a leg can put on its foot (N): about stall torque / lever.
LEG_MAX_FORCE_N = 40.0
#: Vertical compliance of a leg (servo play and structure): a spring along the leg.
LEG_STIFFNESS_N_M = 600.0
LEG_DAMPING_N_S_M = 40.0
SPRING_REST_M = 0.1
#: Half length of the vertical groove the foot slides in.
GROOVE_M = 0.03
#: TC joint positions on the torso (body frame, m), in LEG_NAMES order.
HIP_X_M = np.array([0.12, 0.0, -0.12, 0.12, 0.0, -0.12])
HIP_Z_M = -TORSO_HEIGHT_M / 2
#: Pose before the first command (degrees, MOTOR_NAMES order): standing, mid stroke.
STANDING_DEG = np.array(
    [25.0, -5.0, -35.0] * 2 + [45.0] * 6 + [-125.0] * 6 + [0.0]
)
SPEED_WINDOW_S = 1.0
FOOT_TYPE = 1
_ROBOT_GROUP = 1

_LEG_JOINTS = np.array([leg_motor_indices(leg) for leg in LEG_NAMES])  # (6, 3)


class BodyError(EmulatorError):
    """Misuse of the body model (bad targets, time step or servo index)."""


@dataclass(frozen=True)
class BodyState:
    """The body's state after a step.

    foot_force_N (6,) float64 and foot_on_ground (6,) bool are in LEG_NAMES
    order; joint_deg (19,) float64 holds the servos' actual angles in
    MOTOR_NAMES order.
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


def leg_kinematics(joint_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Feet positions and Jacobians from the 19 joint angles (degrees).

    Returns feet (6, 2) float64 (x forward, z up, body frame, m) and
    jacobians (6, 2, 3) float64: d(x, z)/d(TC, CTr, FTi) per radian.
    """
    q = np.radians(np.asarray(joint_deg, dtype=np.float64)[_LEG_JOINTS])  # (6, 3)
    alpha = q[:, 0]
    eps = q[:, 1] - math.radians(45.0) + FEMUR_STANCE_RAD
    delta = -q[:, 2] - math.radians(KNEE_OFFSET_DEG)  # knee deflection of the tibia from the femur
    tib = delta - eps  # tibia angle below horizontal
    r = COXA_M + FEMUR_M * np.cos(eps) + TIBIA_M * np.cos(tib)
    h = -FEMUR_M * np.sin(eps) + TIBIA_M * np.sin(tib)
    dr_de = -FEMUR_M * np.sin(eps) + TIBIA_M * np.sin(tib)
    dr_dd = -TIBIA_M * np.sin(tib)
    dh_de = -FEMUR_M * np.cos(eps) - TIBIA_M * np.cos(tib)
    dh_dd = TIBIA_M * np.cos(tib)
    sa, ca = np.sin(alpha), np.cos(alpha)
    feet = np.stack([HIP_X_M + r * sa, HIP_Z_M - h], axis=1)
    jac = np.zeros((6, 2, 3))
    jac[:, 0, 0] = r * ca
    jac[:, 0, 1] = sa * dr_de
    jac[:, 0, 2] = -sa * dr_dd
    jac[:, 1, 1] = -dh_de
    jac[:, 1, 2] = -dh_dd
    return feet, jac


class Robot:
    """The AMOS II body walking on a course; see the module docstring."""

    def __init__(self, course: Course, seed: int = 0, servo_spec: ServoSpec = ServoSpec()) -> None:
        self.course = course
        self._servos = Servos(STANDING_DEG, servo_spec)
        self._space = pymunk.Space()
        self._space.gravity = (0.0, -GRAVITY)
        self._space.iterations = 15
        self._ground = Ground(self._space, course, seed)
        self._ground.ensure(-1.0, 2.0)

        feet, _ = leg_kinematics(self._servos.angle_deg)
        stand_z = self._ground.height_at(0.0) - feet[:, 1].min() + FOOT_RADIUS_M + 0.002
        torso = pymunk.Body(TORSO_MASS_KG, pymunk.moment_for_box(TORSO_MASS_KG, (TORSO_LENGTH_M, TORSO_HEIGHT_M)))
        torso.position = (0.0, stand_z)
        torso_shape = pymunk.Poly.create_box(torso, (TORSO_LENGTH_M, TORSO_HEIGHT_M))
        torso_shape.friction = 0.5
        torso_shape.filter = pymunk.ShapeFilter(group=_ROBOT_GROUP)
        self._space.add(torso, torso_shape)
        self._torso = torso
        self._x0 = torso.position.x

        self._feet: list[pymunk.Body] = []
        self._pivots: list[tuple[pymunk.GrooveJoint, pymunk.DampedSpring]] = []
        self._leg_of: dict[pymunk.Shape, int] = {}
        for leg in range(6):
            foot = pymunk.Body(FOOT_MASS_KG, float("inf"))  # feet do not roll
            foot.position = torso.local_to_world(tuple(feet[leg]))
            shape = pymunk.Circle(foot, FOOT_RADIUS_M)
            shape.friction = 1.0
            shape.collision_type = FOOT_TYPE
            shape.filter = pymunk.ShapeFilter(group=_ROBOT_GROUP)
            x, z = feet[leg]
            groove = pymunk.GrooveJoint(torso, foot, (x, z + GROOVE_M), (x, z - GROOVE_M), (0.0, 0.0))
            groove.max_force = LEG_MAX_FORCE_N
            groove.error_bias = 1e-6
            groove.collide_bodies = False
            spring = pymunk.DampedSpring(torso, foot, (x, z + SPRING_REST_M), (0.0, 0.0), SPRING_REST_M,
                                         LEG_STIFFNESS_N_M, LEG_DAMPING_N_S_M)
            spring.collide_bodies = False
            self._space.add(foot, shape, groove, spring)
            self._feet.append(foot)
            self._pivots.append((groove, spring))
            self._leg_of[shape] = leg
        self._space.on_collision(FOOT_TYPE, GROUND_TYPE, pre_solve=self._pre_solve, post_solve=self._post_solve)

        self._torque = np.zeros(len(MOTOR_NAMES))
        self._contact_impulse = np.zeros((6, 2))  # world frame, on the foot, this substep
        self._load_N = np.zeros(6)  # normal force per foot, previous substep
        self._load_next = np.zeros(6)  # normal force per foot, this substep
        self._drag_force = np.zeros((6, 2))  # world frame, on the foot
        self._stroke_m_s = np.zeros(6)  # foot x speed relative to the torso
        self._substep_dt = MAX_SUBSTEP_S
        self._t = 0.0
        self._energy = 0.0
        self._current = IDLE_CURRENT_A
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
        self._substep_dt = sub
        force_sum = np.zeros(6)
        touch = np.zeros(6, dtype=int)
        for _ in range(n):
            loads = self._substep(sub)
            force_sum += loads
            touch += loads > 0
        self._t += dt
        x = self._torso.position.x - self._x0
        self._history.append((self._t, x))
        while len(self._history) > 2 and self._t - self._history[1][0] >= SPEED_WINDOW_S:
            self._history.popleft()
        self._ground.ensure(self._torso.position.x - 1.0, self._torso.position.x + 1.0)
        self._state = self._make_state(force_sum / n, touch > n // 2)

    @property
    def state(self) -> BodyState:
        return self._state

    # -- physics ----------------------------------------------------------

    def _substep(self, dt: float) -> np.ndarray:
        servos = self._servos
        servos.step(dt, self._torque)
        feet, jac = leg_kinematics(servos.angle_deg)
        qdot = np.radians(servos.velocity_deg_s)[_LEG_JOINTS]  # (6, 3)
        self._stroke_m_s = np.einsum("lj,lj->l", jac[:, 0, :], qdot)
        torso = self._torso
        velocities_before = []
        for leg, (foot, pivot) in enumerate(zip(self._feet, self._pivots)):
            groove, spring = pivot
            x, z = float(feet[leg, 0]), float(feet[leg, 1])
            groove.groove_a = (x, z + GROOVE_M)
            groove.groove_b = (x, z - GROOVE_M)
            spring.anchor_a = (x, z + SPRING_REST_M)
            velocities_before.append(foot.velocity)
            self._apply_drag(leg, foot)
        self._contact_impulse[:] = 0.0
        self._space.step(dt)
        # Force the leg put on each foot: m·Δv/dt + m·g − contact − drag, in the body frame.
        cos_t, sin_t = math.cos(torso.angle), math.sin(torso.angle)
        force_body = np.zeros((6, 2))
        for leg, foot in enumerate(self._feet):
            dv = foot.velocity - velocities_before[leg]
            fx = FOOT_MASS_KG * dv.x / dt - self._contact_impulse[leg, 0] / dt - self._drag_force[leg][0]
            fz = FOOT_MASS_KG * dv.y / dt + FOOT_MASS_KG * GRAVITY - self._contact_impulse[leg, 1] / dt \
                - self._drag_force[leg][1]
            force_body[leg] = (cos_t * fx + sin_t * fz, -sin_t * fx + cos_t * fz)
        torque = np.zeros(len(MOTOR_NAMES))
        torque[_LEG_JOINTS] = np.einsum("lij,li->lj", jac, force_body)
        self._torque = torque
        current = IDLE_CURRENT_A + float(servos.current_A(torque).sum())
        self._current = min(current, MAX_CURRENT_A)
        self._energy += self._current * SUPPLY_V * dt
        loads = self._load_next
        self._load_N = loads
        self._load_next = np.zeros(6)
        return loads

    def _apply_drag(self, leg: int, foot: pymunk.Body) -> None:
        model = self._ground.model_at(foot.position.x)
        self._drag_force[leg] = 0.0
        if model.drag_N_s_m > 0:
            above = foot.position.y - FOOT_RADIUS_M - self._ground.height_at(foot.position.x)
            if above < model.stem_height_m:
                v = foot.velocity
                self._drag_force[leg] = (-model.drag_N_s_m * v.x, -model.drag_N_s_m * v.y)
                foot.force = tuple(self._drag_force[leg])

    def _pre_solve(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        foot_shape, ground_shape = arbiter.shapes
        leg = self._leg_of[foot_shape]
        model: GroundModel = self._ground.models[ground_shape]
        if model.slip_max > 0 and abs(arbiter.normal.y) > 0.7:  # slip on top faces, not on block sides
            load = self._load_N[leg] / (TOTAL_MASS_KG * GRAVITY)
            stroke = self._stroke_m_s[leg]
            slip = min(model.slip_max, model.slip_per_speed_s_m * abs(stroke) + model.slip_per_load * load)
            arbiter.surface_velocity = (slip * stroke, 0.0)

    def _post_solve(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        leg = self._leg_of[arbiter.shapes[0]]
        j = arbiter.total_impulse
        n = arbiter.normal
        self._contact_impulse[leg, 0] += j.x  # total_impulse is the impulse on the foot (shape a)
        self._contact_impulse[leg, 1] += j.y
        self._load_next[leg] += abs(j.x * n.x + j.y * n.y) / self._substep_dt

    def _make_state(self, force: np.ndarray, on_ground: np.ndarray) -> BodyState:
        torso = self._torso
        x = torso.position.x - self._x0
        t0, x0 = self._history[0]
        speed = (x - x0) / (self._t - t0) if self._t > t0 else 0.0
        segment = self.course.terrain_at(x)
        return BodyState(
            t_s=self._t,
            x_m=x,
            z_m=torso.position.y,
            pitch_deg=math.degrees(torso.angle),
            speed_m_s=speed,
            foot_force_N=force,
            foot_on_ground=on_ground,
            joint_deg=self._servos.angle_deg.copy(),
            current_A=self._current,
            energy_J=self._energy,
            terrain=segment.terrain,
            group=segment.group,
        )
