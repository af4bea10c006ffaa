"""The feet's contact model: ground forces on six round feet, and the contact state they leave.

See emulator.body's docstring for the model. `FeetContacts.advance` runs one
physics substep of it on plain floats, one foot at a time: on six values
numpy's per-call cost is most of the work, and each operation here is the
same IEEE operation, in the same order, as the array form it replaced (ties
of np.minimum / np.maximum go to the second operand, and so do the
conditional expressions below), so the results are the same bit for bit
(tests/test_emulator_reference.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from emulator.terrain import GROUND_MODELS, MODEL_ORDER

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

_MODELS = tuple(GROUND_MODELS[g] for g in MODEL_ORDER)
#: Normal stiffness of pad and ground in series, per ground model (MODEL_ORDER).
_K_SERIES = tuple(1.0 / (1.0 / FOOT_STIFFNESS_N_M + 1.0 / m.stiffness_N_m) for m in _MODELS)


class FeetContacts:
    """Six feet's contact state (lists of six floats or bools, LEG_NAMES order) and its update.

    in_contact: the foot touched after the last substep; anchor_x: where its
    stick–slip spring holds it (world x, m); sink: plastic sinkage of its
    footprint (m); loosened: slip fraction of the footprint's soil;
    shear_rate: the foot's sweep speed, low-passed (m/s); bed: loosened
    fraction of the soil bed under the robot.
    """

    def __init__(self, foot_radius_m: float, weight_N: float) -> None:
        self.radius = foot_radius_m
        self.weight = weight_N
        self.in_contact = [False] * 6
        self.anchor_x = [0.0] * 6
        self.sink = [0.0] * 6
        self.loosened = [0.0] * 6
        self.shear_rate = [0.0] * 6
        self.bed = 0.0

    def advance(self, dt: float, height: Sequence[float], model: Sequence[int], px: Sequence[float],
                pz: Sequence[float], vx: Sequence[float], vz: Sequence[float], stroke_x: Sequence[float],
                push: Sequence[float]) -> tuple[list[float], list[float], list[float]]:
        """Advance every foot's contact state by dt; return the ground forces fx, fz (world frame) and loads.

        Per foot: ground height under it and its ground model's index, foot
        centre px, pz and velocity vx, vz (world, m and m/s), its stroke
        along x and the TC sweep's part of it (m/s). First each foot's
        normal contact (touching, normal force, the soil its sweep shears),
        then the bed, then each foot's tangential force and drag.
        """
        radius, in_contact, anchor_x, sinks, loosened, rates = (
            self.radius, self.in_contact, self.anchor_x, self.sink, self.loosened, self.shear_rate)
        shear_gain = min(dt / SHEAR_TIME_S, 1.0)
        touchings, loads, sheared_most = [], [], 0.0
        for i, (h, mi, x, z, vzi, pushi) in enumerate(zip(height, model, px, pz, vz, push)):
            m = _MODELS[mi]
            bottom = z - radius
            sink = sinks[i]
            was_in = in_contact[i]
            if not was_in and bottom > h:
                sink = 0.0  # lifted clear of the soil: the next touch-down makes a new footprint
            # -- normal contact on the top of the cell, with plastic sinkage --
            k = _K_SERIES[mi]
            pen = h - sink - bottom
            bearing = m.bearing_N_m
            if pen > 0 and math.isfinite(bearing) and sink < m.sink_max_m:
                give = (k * pen - bearing * sink) / (k + bearing)
                give = give if give > 0.0 else 0.0
                room = m.sink_max_m - sink
                give = give if give < room else room
                sink += give
                pen -= give
            sinks[i] = sink
            pad = 0.0
            if pen > 0:
                pad = k * pen - FOOT_DAMPING_N_S_M * vzi
                pad = pad if pad > 0.0 else 0.0
            reach = pen / PLUNGER_M + 1.0
            reach = reach if reach > 0.0 else 0.0
            plunger = PLUNGER_N * (reach if reach < 1.0 else 1.0)
            touching = plunger > 0
            # -- a loaded foot's sweep shears the soil; the soil responds to its rate over SHEAR_TIME_S --
            new = touching and not was_in
            if new:
                anchor_x[i] = x
            rate = rates[i]
            rate += shear_gain * ((abs(pushi) if pad > 0 else 0.0) - rate)
            rates[i] = rate
            # Soil sheared past its yield by a fast sweep stays loosened under the footprint until the foot lifts.
            loose = 0.0 if (not touching or new) else loosened[i]
            sheared = 0.0
            if touching:
                excess = rate - m.slip_onset_m_s
                sheared = m.slip_per_speed_s_m * (excess if excess > 0.0 else 0.0)
                sheared = sheared if sheared < m.slip_max else m.slip_max
            loosened[i] = loose if loose > sheared else sheared
            touchings.append(touching)
            loads.append(pad + plunger)
            if i == 0 or sheared > sheared_most:  # max(): the first of equal values
                sheared_most = sheared
        self.bed += min(dt / BED_TIME_S, 1.0) * (sheared_most - self.bed)
        bed_now, weight = self.bed, self.weight
        fx, fz = [], []
        for i, (h, mi, x, z, vxi, vzi, sx, touching, fn) in enumerate(
                zip(height, model, px, pz, vx, vz, stroke_x, touchings, loads)):
            m = _MODELS[mi]
            # Repeated fast sweeps loosen the bed the robot stands on: every footprint in it starts loosened.
            bed = bed_now if touching and math.isfinite(m.bearing_N_m) else 0.0
            loose = loosened[i]
            loose = loose if loose > bed else bed
            loosened[i] = loose
            slip = loose + m.slip_per_load * fn / weight
            slip = m.slip_max if m.slip_max < slip else slip
            flow = slip * sx * dt if touching else 0.0
            anchor = anchor_x[i] + flow
            # Damping acts on the foot's speed over its anchor (the soil under it may be flowing).
            ft = -ANCHOR_STIFFNESS_N_M * (x - anchor) - ANCHOR_DAMPING_N_S_M * (vxi - flow / dt)
            limit = m.friction * (1.0 - loose) * fn  # loosened soil has lost its shear strength
            sliding = touching and abs(ft) > limit
            if touching:
                ft = ft if ft > -limit else -limit
                ft = ft if ft < limit else limit
            else:
                ft = 0.0
            moved = x + ft / ANCHOR_STIFFNESS_N_M - anchor if sliding else 0.0
            if sliding:
                anchor += moved
            anchor_x[i] = anchor
            if touching:
                sink = sinks[i]
                dug = sink + m.dig_per_m * (abs(moved) + abs(flow))
                deepest = m.sink_max_m if m.sink_max_m > sink else sink
                sinks[i] = dug if dug < deepest else deepest
            in_contact[i] = touching
            # -- drag: stems, and soil ploughed by a submerged foot moving forward or up --
            bottom = z - radius
            depth = h - bottom
            plough = m.plough_N_s_m2 * (depth if depth > 0.0 else 0.0)
            f_x = ft - plough * (vxi if vxi > 0.0 else 0.0)
            f_z = fn - plough * (vzi if vzi > 0.0 else 0.0)
            stems = m.drag_N_s_m if bottom - h < m.stem_height_m else 0.0
            fx.append(f_x - stems * vxi)
            fz.append(f_z - stems * vzi)
        return fx, fz, loads
