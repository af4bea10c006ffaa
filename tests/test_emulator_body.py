"""The emulator's body: courses, servos, pymunk contacts, current, walking."""

from __future__ import annotations


import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from emulator.body import TOTAL_MASS_KG, BodyError, Robot
from emulator.course import GROUPS, TERRAIN_CLASSES, Course, CourseError, Segment, group_of, load_course, parse_course
from emulator.joints import LEG_NAMES, LIMITS_DEG, MOTOR_NAMES, command_to_degrees, leg_motor_indices
from emulator.servo import Servos, ServoSpec
from emulator.terrain import Ground

STANDING = Robot(Course.uniform("stiff")).state.joint_deg


# -- courses -----------------------------------------------------------------


def test_fixture_courses_load(fixtures_dir):
    course = load_course(fixtures_dir / "courses" / "sand_gravel_floor.toml")
    assert [s.terrain for s in course.segments] == ["sand", "gravel", "floor"]
    assert course.terrain_at(0.5).group == "loose"
    assert course.terrain_at(2.0).group == "rough"
    assert course.terrain_at(4.0).terrain == "floor"
    assert course.terrain_at(1e6).terrain == "floor"  # beyond the end: the last segment
    assert course.terrain_at(-1.0).terrain == "sand"
    for path in (fixtures_dir / "courses").glob("*.toml"):
        assert load_course(path).length_m > 0


def test_groups_of_the_classes():
    assert {group_of(t) for t in ("asphalt", "brick", "floor", "pavement")} == {"stiff"}
    assert (group_of("gravel"), group_of("sand"), group_of("grass")) == ("rough", "loose", "vegetated")
    assert set(TERRAIN_CLASSES.values()) == set(GROUPS)
    assert Course.uniform("loose").segments == (Segment("sand", 100.0),)
    assert Course.uniform("brick", 3.0).terrain_at(1.0).group == "stiff"


def test_unknown_terrain_names_the_valid_ones(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[[segment]]\nterrain = "lava"\nlength_m = 1.0\n')
    with pytest.raises(CourseError, match="lava.*asphalt, brick, floor, grass, gravel, pavement, sand"):
        load_course(path)
    with pytest.raises(CourseError, match="valid terrains"):
        Course.uniform("mud")


@pytest.mark.parametrize(
    "text, message",
    [
        ("[[segment]\nterrain = 'sand'", "not valid TOML"),
        ("title = 'no segments'", "at least one"),
        ("[[segment]]\nlength_m = 1.0", "terrain"),
        ("[[segment]]\nterrain = 'sand'", "length_m"),
        ("[[segment]]\nterrain = 'sand'\nlength_m = -2", "positive"),
        ("[[segment]]\nterrain = 'sand'\nlength_m = true", "length_m"),
        ("[[segment]]\nterrain = 'sand'\nlength_m = 1e300", "above 10000 m"),
    ],
)
def test_malformed_course_files(text, message):
    with pytest.raises(CourseError, match=message):
        parse_course(text)


def test_other_tables_are_ignored():
    course = parse_course('[faults]\nstuck = "CR0"\n[[segment]]\nterrain = "grass"\nlength_m = 2\n')
    assert course.segments == (Segment("grass", 2.0),)


# -- servos ------------------------------------------------------------------


def test_servo_speed_limit_and_joint_limits():
    servos = Servos(np.zeros(19), ServoSpec())
    targets = np.zeros(19)
    targets[0] = 60.0
    targets[6] = 500.0  # beyond the CTr limit
    servos.set_targets(targets)
    for _ in range(10):
        servos.step(0.005, np.zeros(19))
    assert 25.0 < servos.angle_deg[0] <= 30.0 + 1e-9  # 0.05 s at 600 deg/s at most
    for _ in range(100):
        servos.step(0.005, np.zeros(19))
    assert servos.angle_deg[0] == pytest.approx(60.0, abs=0.5)
    assert servos.angle_deg[6] == pytest.approx(LIMITS_DEG[6, 1])


def test_servo_slows_under_load_and_stalls():
    middle = LIMITS_DEG.mean(axis=1)
    free, loaded = Servos(middle), Servos(middle)
    targets = middle + 10.0
    free.set_targets(targets)
    loaded.set_targets(targets)
    against = np.full(19, 2.0)  # same sign as the motion: the load resists it
    for _ in range(5):
        free.step(0.004, np.zeros(19))
        loaded.step(0.004, against)
    assert np.all(loaded.angle_deg < free.angle_deg)
    assert np.all(loaded.current_A(against) > free.current_A(np.zeros(19)))


# -- the body ----------------------------------------------------------------


def step_for(robot: Robot, seconds: float, angles: np.ndarray | None = None) -> None:
    for _ in range(int(round(seconds / 0.0372))):
        if angles is not None:
            robot.set_targets(angles)
        robot.step()


def test_standing_robot_carries_its_weight_on_six_feet():
    robot = Robot(Course.uniform("stiff"))
    step_for(robot, 1.0)
    s = robot.state
    assert s.foot_on_ground.shape == (6,) and s.foot_on_ground.all()
    assert s.foot_force_N.sum() == pytest.approx(TOTAL_MASS_KG * 9.81, rel=0.05)
    assert np.all(s.foot_force_N > 3.0)
    assert abs(s.speed_m_s) < 0.005 and abs(s.pitch_deg) < 2.0
    assert 1.0 < s.current_A < 5.0
    assert s.energy_J == pytest.approx(s.current_A * 5.0 * s.t_s, rel=0.2)
    assert (s.terrain, s.group) == ("floor", "stiff")
    assert s.joint_deg.shape == (19,)


def test_lifted_leg_leaves_the_ground():
    robot = Robot(Course.uniform("stiff"))
    angles = STANDING.copy()
    _, ctr, _ = leg_motor_indices("R1")
    angles[ctr] = 75.0
    step_for(robot, 1.0, angles)
    s = robot.state
    assert not s.foot_on_ground[LEG_NAMES.index("R1")]
    assert s.foot_force_N[LEG_NAMES.index("R1")] == 0.0
    assert s.foot_on_ground.sum() == 5
    assert s.joint_deg[ctr] == pytest.approx(75.0, abs=0.5)


def test_stuck_servo_stays_and_draws_stall_current():
    robot, moved, still = (Robot(Course.uniform("stiff")) for _ in range(3))
    index = MOTOR_NAMES.index("TR1")
    robot.stick_servo(index)
    angles = STANDING.copy()
    angles[index] += 20.0
    step_for(robot, 0.5, angles)
    step_for(moved, 0.5, angles)
    step_for(still, 0.5)
    assert robot.state.joint_deg[index] == pytest.approx(STANDING[index])
    assert moved.state.joint_deg[index] == pytest.approx(STANDING[index] + 20.0, abs=0.5)
    assert robot.state.current_A > still.state.current_A + 0.3


def test_misuse_is_a_clear_error():
    robot = Robot(Course.uniform("stiff"))
    with pytest.raises(BodyError):
        robot.set_targets(np.zeros(18))
    with pytest.raises(BodyError):
        robot.set_targets(np.full(19, np.nan))
    with pytest.raises(BodyError):
        robot.step(0.0)
    with pytest.raises(BodyError):
        robot.stick_servo(19)


def test_real_time_steps_of_any_length():
    robot = Robot(Course.uniform("stiff"))
    for dt in (0.001, 0.013, 0.09, 0.0372):
        robot.step(dt)
    assert robot.state.t_s == pytest.approx(0.001 + 0.013 + 0.09 + 0.0372)
    assert robot.state.foot_on_ground.all()


@settings(max_examples=15, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=19, max_size=19), st.sampled_from(sorted(GROUPS)))
def test_any_pose_keeps_the_current_encodable(fractions, group):
    robot = Robot(Course.uniform(group))
    angles = LIMITS_DEG[:, 0] + np.array(fractions) * (LIMITS_DEG[:, 1] - LIMITS_DEG[:, 0])
    for _ in range(8):
        robot.set_targets(angles)
        robot.step()
        s = robot.state
        assert 0.0 <= s.current_A <= 67.0
        assert np.all(np.isfinite(s.foot_force_N)) and np.all(s.foot_force_N >= 0.0)
        assert np.isfinite(s.x_m) and np.isfinite(s.z_m)


def test_rough_ground_is_uneven_and_seeded():
    import pymunk

    def ground_heights(course, seed, xs, foot_radius=0.0):
        ground = Ground(pymunk.Space(), course, seed)
        ground.ensure(min(xs) - 0.1, max(xs) + 0.1)
        return [float(h) for h in ground.surface_under(np.asarray(xs), np.full(len(xs), 0.05), foot_radius)]

    course = Course.uniform("rough")
    heights = [h for seed in (0, 1) for h in ground_heights(course, seed, [0.02, 0.07, 0.12])]
    again = ground_heights(course, 0, [0.02, 0.07, 0.12])
    assert heights[:3] == again
    assert heights[:3] != heights[3:]
    assert max(heights) > 0.005
    assert max(abs(h) for h in ground_heights(Course.uniform("stiff"), 0, list(np.linspace(-2, 5, 50)))) < 1e-12
    # A round foot rests on the stones' tops: never below the line under its centre, above it in the dips.
    xs = list(np.linspace(0.0, 1.0, 101))
    line, foot = ground_heights(course, 0, xs), ground_heights(course, 0, xs, foot_radius=0.012)
    assert all(f >= h - 1e-12 for f, h in zip(foot, line))
    assert max(f - h for f, h in zip(foot, line)) > 2e-5


# -- walking with the production controller's commands ----------------------


def walk(group: str, c: float, seconds: float, direction: str = "forward"):
    from emulator.sweep import controller_trace

    trace = controller_trace(c, 200 + int(seconds / 0.0372), direction)
    robot = Robot(Course.uniform(group))
    angles = command_to_degrees(trace.commands[200:])
    states = []
    for row in angles:
        robot.set_targets(row)
        robot.step()
        states.append(robot.state)
    return states


def test_tripod_walks_forward_on_stiff_ground():
    states = walk("stiff", 0.19, 12.0)
    start, end = states[len(states) // 3], states[-1]
    speed = (end.x_m - start.x_m) / (end.t_s - start.t_s)
    assert 0.08 < speed < 0.35  # the model walks at about 0.18 m/s (real AMOS II: 0.1-0.2)
    assert end.speed_m_s > 0.05
    assert abs(end.pitch_deg) < 10.0
    contacts = np.array([s.foot_on_ground for s in states])
    assert contacts.all(axis=1).mean() < 0.9  # legs do lift
    assert contacts.sum(axis=1).min() >= 2
    current = np.array([s.current_A for s in states[len(states) // 3:]])
    assert 1.5 < current.mean() < 12.0


def test_backward_input_walks_backward_and_stop_stops():
    back = walk("stiff", 0.19, 10.0, "backward")
    assert back[-1].x_m < -0.3
    stop = walk("stiff", 0.19, 10.0, "stop")
    assert abs(stop[-1].x_m - stop[len(stop) // 3].x_m) < 0.05
    assert not np.array([s.foot_on_ground for s in stop]).all()  # it still steps in place


def test_loose_ground_loses_more_distance_with_the_fast_gait():
    ratios = []
    for c in (0.04, 0.19):
        stiff, loose = walk("stiff", c, 12.0), walk("loose", c, 12.0)
        ratios.append((loose[-1].x_m - loose[100].x_m) / (stiff[-1].x_m - stiff[100].x_m))
    slow, fast = ratios
    assert 0.0 < fast < slow < 1.0
