"""The robot's body: a planar (sagittal) model of the torso and six legs.

The torso is one rigid pymunk body (its belly collides with the ground). The
legs are massless: each foot sits where its three servo angles put it
(forward kinematics of TC swing, CTr lift, FTi extension, projected onto the
sagittal plane; the tibia hangs about vertically in stance, so FTi changes
reach sideways, out of the plane, and hardly the foot's height). Every
substep pymunk finds where each round foot touches the ground's segments
(emulator.terrain.Ground.surface_under), and an explicit contact model gives
the forces there:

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

from emulator.course import Course
from emulator.errors import EmulatorError
from emulator.joints import LEG_NAMES, MOTOR_NAMES, leg_motor_indices
from emulator.servo import Servos, ServoSpec
from emulator.terrain import MODEL_PARAMS, ROBOT_FILTER, Ground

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
#: Foot pad and leg structure, normal to the ground: about 3 mm under the
#: weight on three feet, so lift-off follows the CTr command within a step.
FOOT_STIFFNESS_N_M = 6000.0
FOOT_DAMPING_N_S_M = 60.0
#: The foot's contact sensor: a light spring plunger standing PLUNGER_M out of
#: the pad; it pushes PLUNGER_N once the pad touches (the sensor's full scale,
#: emulator.sensors.FOOT_FULL_SCALE_N), so a touching foot reads as down
#: whatever share of the weight it carries.
PLUNGER_M = 0.008
PLUNGER_N = 3.0
#: Stick–slip spring of a foot to its anchor on the ground: the compliance
#: of the leg along the stroke (TC servo position loop and gear backlash, a
#: few degrees under a newton-metre, and the plastic leg) in series with the
#: pad. Soft enough that stance legs whose TC sweeps disagree share the load
#: elastically, so the body walks at about the mean of their stroke speeds
#: instead of being held back by the slowest foot slipping.
ANCHOR_STIFFNESS_N_M = 600.0
ANCHOR_DAMPING_N_S_M = 20.0
#: Time over which yielding soil responds to a foot's sweep speed (the
#: servos follow each 0.0372 s command in a burst, which the soil averages).
SHEAR_TIME_S = 0.05
#: Time over which repeated fast sweeps loosen (and a calm gait lets settle) the soil bed.
BED_TIME_S = 1.0
#: TC joint positions on the torso (body frame, m), in LEG_NAMES order.
HIP_X_M = np.array([0.12, 0.0, -0.12, 0.12, 0.0, -0.12])
HIP_Z_M = -TORSO_HEIGHT_M / 2
#: Pose before the first command (degrees, MOTOR_NAMES order): standing, mid stroke.
STANDING_DEG = np.array(
    [25.0, -5.0, -35.0] * 2 + [45.0] * 6 + [-125.0] * 6 + [0.0]
)
SPEED_WINDOW_S = 1.0
#: A foot is on the ground when its normal force exceeds this (N, half the
#: plunger's travel) for most of a step.
ON_GROUND_N = PLUNGER_N / 2

_LEG_JOINTS = np.array([leg_motor_indices(leg) for leg in LEG_NAMES])  # (6, 3)
_P = MODEL_PARAMS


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

        self._torque = np.zeros(len(MOTOR_NAMES))
        self._in_contact = np.zeros(6, dtype=bool)
        self._anchor_x = np.zeros(6)
        self._sink = np.zeros(6)
        self._loosened = np.zeros(6)  # slip fraction of each footprint's soil
        self._bed = 0.0  # loosened fraction of the soil bed under the robot
        self._shear_rate = np.zeros(6)  # each foot's sweep speed, low-passed (m/s)
        self._load = np.zeros(6)  # normal force per foot, last substep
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
        force_sum = np.zeros(6)
        touch = np.zeros(6, dtype=int)
        for _ in range(n):
            self._substep(sub)
            force_sum += self._load
            touch += self._load > ON_GROUND_N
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

    def _substep(self, dt: float) -> None:
        servos = self._servos
        servos.step(dt, self._torque)
        feet_b, jac = leg_kinematics(servos.angle_deg)
        qdot = np.radians(servos.velocity_deg_s)[_LEG_JOINTS]  # (6, 3)
        stroke_b = np.einsum("lij,lj->li", jac, qdot)  # foot velocity relative to the torso, body frame
        torso = self._torso
        c, s = math.cos(torso.angle), math.sin(torso.angle)
        rot = np.array([[c, -s], [s, c]])
        arm = feet_b @ rot.T  # (6, 2) world-frame offsets of the feet from the torso centre
        px = torso.position.x + arm[:, 0]
        pz = torso.position.y + arm[:, 1]
        stroke = stroke_b @ rot.T
        push = jac[:, 0, 0] * qdot[:, 0]  # the TC sweep's part of the stroke (body x)
        w = torso.angular_velocity
        vx = torso.velocity.x - w * arm[:, 1] + stroke[:, 0]
        vz = torso.velocity.y + w * arm[:, 0] + stroke[:, 1]

        fx, fz, load = self._foot_forces(dt, px, pz, vx, vz, stroke[:, 0], push)
        self._load = load
        torso.force = (float(fx.sum()), float(fz.sum()))
        torso.torque = float((arm[:, 0] * fz - arm[:, 1] * fx).sum())
        # The legs hold the feet against the ground forces: torque = Jᵀ · (−F) in the body frame.
        f_body = -np.stack([c * fx + s * fz, -s * fx + c * fz], axis=1)
        torque = np.zeros(len(MOTOR_NAMES))
        torque[_LEG_JOINTS] = np.einsum("lij,li->lj", jac, f_body)
        self._torque = torque
        self._space.step(dt)
        current = IDLE_CURRENT_A + float(servos.current_A(torque).sum())
        self._current = min(current, MAX_CURRENT_A)
        self._energy += self._current * SUPPLY_V * dt

    def _foot_forces(self, dt: float, px: np.ndarray, pz: np.ndarray, vx: np.ndarray, vz: np.ndarray,
                     stroke_x: np.ndarray, push: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ground forces on the feet (world frame) and each foot's normal load: three float64 (6,)."""
        height = self._ground.surface_under(px, pz, FOOT_RADIUS_M)
        model = self._ground.model_index(px)
        bottom = pz - FOOT_RADIUS_M
        sink = self._sink
        # Lifted clear of the soil: the next touch-down makes a new footprint.
        sink[(~self._in_contact) & (bottom > height)] = 0.0

        # -- normal contact on the top of the cell, with plastic sinkage --
        bearing = _P["bearing_N_m"][model]
        sink_max = _P["sink_max_m"][model]
        k_ground = _P["stiffness_N_m"][model]
        k = 1.0 / (1.0 / FOOT_STIFFNESS_N_M + 1.0 / k_ground)  # pad and ground in series
        pen = height - sink - bottom
        yielding = (pen > 0) & np.isfinite(bearing) & (sink < sink_max)
        if yielding.any():
            ky, b = k[yielding], bearing[yielding]
            give = np.maximum((ky * pen[yielding] - b * sink[yielding]) / (ky + b), 0.0)
            give = np.minimum(give, sink_max[yielding] - sink[yielding])
            sink[yielding] += give
            pen[yielding] -= give
        pad = np.where(pen > 0, np.maximum(k * pen - FOOT_DAMPING_N_S_M * vz, 0.0), 0.0)
        plunger = PLUNGER_N * np.minimum(np.maximum(pen / PLUNGER_M + 1.0, 0.0), 1.0)
        touching = plunger > 0
        fn = pad + plunger

        # -- tangential: stick–slip to the anchor, soil flowing back under a pushing foot --
        new = touching & ~self._in_contact
        anchor = self._anchor_x
        anchor[new] = px[new]
        weight = TOTAL_MASS_KG * GRAVITY
        # A loaded foot's sweep shears the soil; the soil responds to its rate over SHEAR_TIME_S.
        rate = self._shear_rate
        rate += min(dt / SHEAR_TIME_S, 1.0) * (np.where(pad > 0, np.abs(push), 0.0) - rate)
        speed = rate
        # Soil sheared past its yield by a fast sweep stays loosened under the footprint until the foot lifts.
        loose = self._loosened
        loose[~touching | new] = 0.0
        sheared = _P["slip_per_speed_s_m"][model] * np.maximum(speed - _P["slip_onset_m_s"][model], 0.0)
        sheared = np.where(touching, np.minimum(sheared, _P["slip_max"][model]), 0.0)
        np.maximum(loose, sheared, out=loose)
        # Repeated fast sweeps loosen the bed the robot stands on: every footprint in it starts loosened.
        self._bed += min(dt / BED_TIME_S, 1.0) * (float(sheared.max()) - self._bed)
        np.maximum(loose, np.where(touching & np.isfinite(bearing), self._bed, 0.0), out=loose)
        slip = np.minimum(_P["slip_max"][model], loose + _P["slip_per_load"][model] * fn / weight)
        flow = np.where(touching, slip * stroke_x * dt, 0.0)
        anchor += flow
        # Damping acts on the foot's speed over its anchor (the soil under it may be flowing).
        ft = -ANCHOR_STIFFNESS_N_M * (px - anchor) - ANCHOR_DAMPING_N_S_M * (vx - flow / dt)
        limit = _P["friction"][model] * (1.0 - loose) * fn  # loosened soil has lost its shear strength
        sliding = touching & (np.abs(ft) > limit)
        ft = np.where(touching, np.minimum(np.maximum(ft, -limit), limit), 0.0)
        moved = np.where(sliding, px + ft / ANCHOR_STIFFNESS_N_M - anchor, 0.0)
        anchor[sliding] += moved[sliding]
        dig = _P["dig_per_m"][model] * (np.abs(moved) + np.abs(flow))
        sink[touching] = np.minimum(sink[touching] + dig[touching], np.maximum(sink_max[touching], sink[touching]))
        self._in_contact = touching
        fx, fz, load = ft, fn.copy(), fn.copy()

        # -- drag: stems, and soil ploughed by a submerged foot moving forward or up --
        depth = np.maximum(height - bottom, 0.0)
        plough = _P["plough_N_s_m2"][model] * depth
        fx = fx - plough * np.maximum(vx, 0.0)
        fz = fz - plough * np.maximum(vz, 0.0)
        stems = np.where(pz - FOOT_RADIUS_M - height < _P["stem_height_m"][model], _P["drag_N_s_m"][model], 0.0)
        fx = fx - stems * vx
        fz = fz - stems * vz
        return fx, fz, load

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
            sinkage_m=self._sink.copy(),
        )

