"""The robot twin against oracles that share no code with its integrator.

* Unpowered (free, or force limits of zero): the motion equals SciPy's adaptive
  DOP853 integration of the planner's forward dynamics, and the energy computed
  from the bodies' own velocities (finite differences of the inverse kinematics,
  ``tests.test_dynamics._energy``) stays constant.
* Position loop off, forces applied: the work of the motor forces equals the
  change of kinetic plus potential energy.
* Position loop on: it holds against gravity without a steady error, a jam and
  a brake hold, and a robot with nothing holding it falls until it hits a
  mechanical limit, which the twin reports instead of integrating nonsense.

Every twin here runs on a fake clock: no wall-clock time is involved.
"""

from __future__ import annotations

import numpy as np
import pytest

from hw_adapter.sim.errors import TwinConfigurationError, TwinInputError
from hw_adapter.sim.twin import AxisMode, LoopGains, RobotTwin
from planner import Pose, Robot
from planner.dynamics import forward_dynamics
from planner.model.pose import rotation_from_rpy
from tests.planner.dynamics.test_dynamics import _energy

STEP = 5e-4


class FakeClock:
    """A clock that moves only when told (s)."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def twin_at(robot: Robot, pose: Pose | None = None, **kw: object) -> tuple[RobotTwin, FakeClock]:
    clock = FakeClock()
    start = robot.home_pose() if pose is None else pose
    return RobotTwin(robot, pose=start, clock=clock, **kw), clock  # type: ignore[arg-type]


def run_to(twin: RobotTwin, clock: FakeClock, t: float) -> None:
    clock.t = t
    twin.advance()


def tilted_pose() -> Pose:
    return Pose(np.array([0.02, -0.015, 0.13]), rotation_from_rpy(np.array([0.1, -0.05, 0.2])))


@pytest.mark.parametrize("how", ["free", "zero_force_limit"])
def test_unpowered_motion_is_the_planners_forward_dynamics(how: str) -> None:
    robot = Robot.paper()
    pose = tilted_pose()
    if how == "free":
        twin, clock = twin_at(robot, pose)
        for i in range(3):
            twin.motor(i).free()
    else:  # the position loops on, but with nothing to push with
        twin, clock = twin_at(robot, pose, gains=LoopGains(force_limit=0.0))
        for i in range(3):
            port = twin.motor(i)
            port.command_position(port.read().position)
    times = np.arange(1, 9) * 0.01
    got_pos, got_twist = [], []
    for t in times:
        run_to(twin, clock, t)
        got_pos.append(twin.pose.position)
        got_twist.append(twin.twist)
        assert np.all(twin.forces == 0.0)
    want = forward_dynamics(
        robot.params,
        robot.mode,
        lambda t, p, u: np.zeros((3, 2)),
        pose,
        np.zeros(6),
        (0.0, float(times[-1])),
        t_eval=times,
    )
    fell = np.abs(want.pose.position[-1] - pose.position).max()
    assert fell > 5e-3, "gravity must move an unheld robot"
    err = np.abs(np.array(got_pos) - want.pose.position).max()
    assert err < 1e-9, f"{how}: position differs by {err:.3g} m after falling {fell:.3g} m"
    np.testing.assert_allclose(np.array(got_twist), want.twist, atol=1e-7)
    if how == "zero_force_limit":
        for i in range(3):
            assert twin.motor(i).read().saturated.all()  # the loop wanted force it had not


def test_free_fall_conserves_the_bodies_energy() -> None:
    robot = Robot.paper()
    pose = tilted_pose()
    twin, clock = twin_at(robot, pose)
    for i in range(3):
        twin.motor(i).free()
    e0 = sum(_energy(robot, twin.pose, twin.twist))
    worst = 0.0
    kinetic = 0.0
    for t in np.arange(1, 9) * 0.01:
        run_to(twin, clock, t)
        kin, pot = _energy(robot, twin.pose, twin.twist)
        worst = max(worst, abs(kin + pot - e0))
        kinetic = kin
    assert kinetic > 1e-3, "it must have fallen"
    assert worst < 1e-9 * kinetic, f"energy drifted by {worst:.3g} J of {kinetic:.3g} J"


def test_work_of_the_motor_forces_is_the_change_of_energy() -> None:
    """Position loop off: sum f . (b(t+h) - b(t)) over periods = delta(kinetic + potential)."""
    robot = Robot.paper()
    twin, clock = twin_at(robot)
    rng = np.random.default_rng(4)
    amp = rng.uniform(2.0, 6.0, (3, 2))
    freq = rng.uniform(3.0, 8.0, (3, 2))
    phase = rng.uniform(0, 2 * np.pi, (3, 2))
    hold = twin.forces.copy()  # what the brakes carried: gravity
    e0 = sum(_energy(robot, twin.pose, twin.twist))
    work = 0.0
    scale = 0.0
    n = round(0.12 / STEP)
    for k in range(n):
        t = k * STEP
        f = hold + amp * np.sin(2 * np.pi * freq * t + phase)
        for i in range(3):
            twin.motor(i).command_force(f[i])
        before = twin.motors
        run_to(twin, clock, t + STEP)
        db = twin.motors - before
        work += float(np.sum(twin.forces * db))
        scale += float(np.sum(np.abs(twin.forces * db)))
    kin, pot = _energy(robot, twin.pose, twin.twist)
    moved = np.abs(twin.motors - robot.inverse_kinematics(robot.home_pose())).max()
    assert moved > 2e-3, "the forces must move the robot"
    assert abs(work - (kin + pot - e0)) < 1e-9 * scale, (
        f"work {work:.9f} J vs energy change {kin + pot - e0:.9f} J (scale {scale:.3g} J)"
    )


def test_the_position_loop_holds_against_gravity_without_steady_error() -> None:
    robot = Robot.paper()
    twin, clock = twin_at(robot)
    start = twin.motors
    for i in range(3):
        twin.motor(i).command_position(start[i])
    run_to(twin, clock, 1.0)
    assert np.abs(twin.motors - start).max() < 1e-7
    static = np.linalg.solve(
        robot.dynamic_terms(robot.home_pose()).jacobian.T,
        robot.dynamic_terms(robot.home_pose()).gravity,
    ).reshape(3, 2)
    np.testing.assert_allclose(twin.forces, static, atol=1e-4)  # the loop carries the weight


def test_brakes_hold_a_disabled_robot_where_it_stands() -> None:
    robot = Robot.paper()
    twin, clock = twin_at(robot, tilted_pose())
    start = twin.motors
    run_to(twin, clock, 2.0)  # every axis starts held by its brake
    assert all(twin.motor(i).read().modes == (AxisMode.HELD, AxisMode.HELD) for i in range(3))
    assert np.abs(twin.motors - start).max() < 1e-6


def test_a_jammed_axis_does_not_follow_its_loop() -> None:
    robot = Robot.paper()
    twin, clock = twin_at(robot)
    start = twin.motors
    ports = [twin.motor(i) for i in range(3)]
    for i, p in enumerate(ports):
        p.command_position(start[i])
    run_to(twin, clock, 0.1)
    ports[0].block(0)
    ports[0].command_position(start[0] + np.array([0.005, 0.0]))
    run_to(twin, clock, 0.6)
    r = ports[0].read()
    limit = twin.gains[0].force_limit
    assert abs(r.position[0] - start[0, 0]) < 2 * limit / 1e5  # the jam's spring, not the loop
    assert r.saturated[0] and abs(r.following_error[0]) > 4e-3
    ports[0].block(0, False)
    run_to(twin, clock, 1.2)
    assert abs(ports[0].read().position[0] - (start[0, 0] + 0.005)) < 1e-6


def test_a_robot_nothing_holds_falls_to_a_mechanical_limit_and_the_twin_says_so() -> None:
    robot = Robot.paper()
    twin, clock = twin_at(robot)
    for i in range(3):
        twin.motor(i).free()
    run_to(twin, clock, 3.0)
    assert twin.failure is not None and twin.failure.reason == "unreachable"
    r = twin.motor(0).read()
    assert r.failed and np.all(np.isfinite(r.position)) and np.all(r.velocity == 0)
    assert np.all(np.isfinite(twin.pose.position))


def test_time_comes_from_the_clock_in_whole_periods_and_runs_are_repeatable() -> None:
    robot = Robot.paper()
    runs = []
    for _ in range(2):
        twin, clock = twin_at(robot)
        port = twin.motor(1)
        target = port.read().position + np.array([0.003, -0.002])
        port.command_position(target, np.zeros(2))
        run_to(twin, clock, 0.01234)
        assert twin.time == pytest.approx(24 * STEP)  # whole periods only
        run_to(twin, clock, 0.3)
        runs.append(twin.motors)
    np.testing.assert_array_equal(runs[0], runs[1])


def test_a_sample_is_the_reading_in_floats_at_every_step() -> None:
    twin, clock = twin_at(Robot.paper())
    port = twin.motor(2)
    port.command_position(port.read().position + np.array([0.004, 0.001]), (0.05, 0.0))
    for k in range(1, 40):
        run_to(twin, clock, k * STEP)
        for i in range(3):
            r, s = twin.motor(i).read(), twin.motor(i).sample()
            assert (s.t, s.x, s.y, s.vx, s.vy, s.failed) == (
                r.t,
                *r.position.tolist(),
                *r.velocity.tolist(),
                r.failed,
            )
            assert all(type(v) is float for v in s[:5])
    assert twin.motor(2).sample().vx != 0.0  # it moved


def test_tracking_window_reports_peak_error_saturation_and_force() -> None:
    robot = Robot.paper()
    twin, clock = twin_at(robot)
    port = twin.motor(2)
    start = port.read().position
    for i in range(3):
        twin.motor(i).command_position(twin.motor(i).read().position)
    run_to(twin, clock, 0.05)
    port.reset_tracking()
    port.command_position(start + np.array([0.004, 0.0]))  # a step: the loop saturates
    run_to(twin, clock, 0.3)
    tr = port.tracking()
    assert tr.window == pytest.approx(0.25)
    assert tr.peak_following_error[0] == pytest.approx(0.004, rel=1e-3)
    assert 0 < tr.saturated_time[0] < 0.1
    assert tr.peak_force[0] == pytest.approx(twin.gains[2].force_limit)
    ended = port.reset_tracking()
    assert ended.saturated_time[0] == tr.saturated_time[0]
    assert port.tracking().window == 0.0


def test_bad_commands_and_parameters_are_refused_with_the_name_at_fault() -> None:
    robot = Robot.paper()
    twin, _ = twin_at(robot)
    port = twin.motor(0)
    for value in (np.nan, np.inf):
        with pytest.raises(TwinInputError) as info:
            port.command_position(np.array([value, 0.0]))
        assert info.value.name == "position"
    with pytest.raises(TwinInputError):
        port.command_force(np.array([0.0, 0.0, 1.0]))
    with pytest.raises(TwinInputError):
        twin.motor(3)
    with pytest.raises(TwinConfigurationError) as cfg:
        LoopGains(bandwidth=-1.0)
    assert cfg.value.name == "bandwidth"
    with pytest.raises(TwinConfigurationError) as where:
        RobotTwin(robot, np.array([[0.4, 0.0], [-0.4, 0.0], [0.0, 0.3]]), clock=FakeClock())
    assert where.value.name == "motors"
