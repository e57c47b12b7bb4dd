"""The approach is a certified plan: its forces, its feed-forward on the wire, its refusals.

Every force here is found from motor positions alone (``tests.support.motor_tracks``:
forward kinematics tracked from home, ``J^-1`` of finite-differenced motor
velocities, central differences, the robot's inverse dynamics), never from the
planner's columns. The case is one where gravity and the coupling through the
links matter: a 6 N force limit (``LOW``) and a plan that starts tilted and
off-centre, approached from home. There the former approach (a ruckig move of
the six motor axes bounded by ``motor_acceleration_limit``, kept here as
:func:`old_ruckig_approach`, clearly not the code under test) needs 1.18 times
the limit; the certified one stays within it.

Under a jerk limit (``JERKY``), which the path planner cannot hold, the approach
is the time-optimal planner's jerk-limited plan: its motor jerk is checked from
its set-point positions alone (third differences at 20 kHz) and it runs on the
simulator.

The executions run on virtual time (``tests.support.hw``); no wall-clock bound.
"""

from __future__ import annotations

from contextlib import ExitStack

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hw_adapter.approach import FK_TOLERANCE, approach_plan
from hw_adapter.controller import StreamMode
from hw_adapter.errors import ExecutionRefusedError
from hw_adapter.execution import ExecutionConfig, approve
from hw_adapter.protocol import LineCodec, Op
from hw_adapter.safety import SafetyConfig, plan_track, preflight
from hw_adapter.states import ExecutionState
from planner import Limits, Pose, Robot, plan_path
from planner.plan.jerk_law import JerkMotion
from planner.plan.plan import Plan
from planner.plan.sampling import uniform_times
from planner.plan.validate import TOLERANCES, validate
from planner.planning.motor_profiles import move_motors
from planner.planning.optimal.planner import plan_time_optimal
from tests.support.hw import RackTime, sim_manager, virtual_execution
from tests.support.motor_tracks import track_forces
from tests.support.realtime import TIMEOUT

ROBOT = Robot.paper()
HOME = ROBOT.home_pose()
HOME_MOTORS = np.asarray(ROBOT.inverse_kinematics(HOME))
LOW = Limits(force=6.0)
"""A force limit where the static load (up to 3.1 N at the plan's start) matters."""
START = Pose(
    HOME.position + np.array([0.04, 0.05, -0.015]),
    Rotation.from_euler("xyz", [7.0, 7.0, 14.0], degrees=True).as_matrix(),
)
DENSE_HZ = 20_000.0
"""Resampling of the approach's law for the independent force check, Hz (20 per 1 ms
set-point): between the stream's samples, not only at them."""
BOUND = LOW.force * (1 + TOLERANCES["force"])
"""What the validator lets a plan reach: the limit and its tolerance, N."""
FEED_FORWARD_TOLERANCE = 1e-5
"""Largest difference of the feed-forward sent from the independent inverse dynamics, N
(measured 1.8e-7 N, live and buffered: finite differences at 50 us)."""
RATE = 1000.0
JERKY = Limits(force=6.0, jerk=1000.0)
"""A motor jerk limit, m/s^3, that binds on a centimetre's move (the path planner refuses it)."""
NEAR_START = Pose(
    HOME.position + np.array([0.01, 0.01, -0.005]),
    Rotation.from_euler("xyz", [2.0, 2.0, 4.0], degrees=True).as_matrix(),
)
"""A plan's start a little over a centimetre from home: the jerk-limited solves stay short
(some 7 s of CPU each, ``PLANAR_OPTIMAL_CODEGEN=0``)."""
SAFETY = SafetyConfig(watchdog=0.035, feedback_timeout=0.1)
MODES = {
    "live": ExecutionConfig(mode=StreamMode.LIVE, safety=SAFETY),
    "buffered": ExecutionConfig(mode=StreamMode.BUFFERED, safety=SAFETY),
}


@pytest.fixture(scope="module")
def plan():
    """A short move from ``START`` under ``LOW``."""
    goal = Pose(START.position + np.array([-0.03, 0.0, 0.0]), START.rotation)
    return plan_path(ROBOT, [START, goal], LOW)


def old_ruckig_approach(limits: Limits, target: np.ndarray, dt: float) -> np.ndarray:
    """THE FORMER APPROACH (not the code under test): its set-point positions (N, 3, 2), m.

    A ruckig move of the six motor axes from home to ``target`` (3, 2), bounded by
    ``motor_acceleration_limit`` (no gravity, no coupling through the links), every
    ``dt`` s: what ``preflight`` streamed before the approach was a plan.
    """
    profile = move_motors(ROBOT.params, limits, HOME_MOTORS, target)
    positions, _, _ = profile.at_time(uniform_times(profile.duration, 1.0 / dt))
    return np.asarray(positions)


def test_the_approach_needs_no_force_beyond_the_limit_between_samples(plan) -> None:
    approved = preflight(plan, ROBOT, LOW, HOME_MOTORS, DENSE_HZ, SafetyConfig(), True)
    approach = approved.approach
    assert approach is not None and approved.approach_certificate is not None
    needed = track_forces(ROBOT, approach.positions, approach.dt, HOME)
    peak = float(np.abs(needed.force).max())
    assert peak <= BOUND, (peak, BOUND)
    # Time-optimal, not merely slow: the force limit binds somewhere.
    assert peak > 0.98 * LOW.force, peak
    assert approved.approach_certificate.ratio("force").ratio == pytest.approx(
        peak / LOW.force, abs=0.01
    )
    # The same check fails the former approach, to the same target on the same grid.
    old = track_forces(ROBOT, old_ruckig_approach(LOW, approved.track.positions[0], 1 / DENSE_HZ),
                       1 / DENSE_HZ, HOME)  # fmt: skip
    assert float(np.abs(old.force).max()) > 1.1 * BOUND, float(np.abs(old.force).max())


@pytest.fixture
def manager():
    """A factory: a homed manager (``LOW`` by default) on the simulator, the bytes sent recorded."""
    with ExitStack() as stack:

        def factory(config: ExecutionConfig, start: np.ndarray, limits: Limits = LOW):
            clock = RackTime()
            m, rack, transports = sim_manager(
                config=config, start=start, record_bytes=True, limits=limits, time=clock
            )
            stack.callback(rack.close)
            stack.enter_context(virtual_execution(clock))
            stack.callback(m.close)
            m.open()
            m.home()
            return m, transports

        yield factory


def sent_setpoints(transport) -> tuple[np.ndarray, np.ndarray]:
    """Positions (N, 2) and force feed-forwards (N, 2) of the set-points on the wire."""
    frames = LineCodec().decode_requests(bytes(transport.sent))
    args = [f[1].args for f in frames if isinstance(f, tuple) and f[1].op in (Op.SP, Op.LSP)]
    rows = np.array([[float(a) for a in row[-6:]] for row in args])
    return rows[:, 0:2], rows[:, 4:6]


@pytest.mark.parametrize("mode", MODES)
def test_the_approach_runs_and_its_feed_forward_is_its_inverse_dynamics(
    manager, plan, mode
) -> None:
    m, transports = manager(MODES[mode], HOME_MOTORS)
    admission = m.admit()
    approved = approve(plan, m.robot, m.limits, admission, approach=True)
    approach = approved.approach
    assert approach is not None
    eid = m.launch(approved).execution_id
    st = m.wait(eid, TIMEOUT)
    assert st.state is ExecutionState.COMPLETED, st.detail
    n = len(approach)
    # What the controllers received first is the approach, with its feed-forward (live,
    # the last set-point of a segment is held at rest: without one).
    checked = n if mode == "buffered" else n - 1
    for i, tr in enumerate(transports):
        positions, forces = sent_setpoints(tr)
        np.testing.assert_allclose(positions[:n], approach.positions[:, i], atol=1e-7)
        np.testing.assert_allclose(forces[:checked], approach.forces[:checked, i], atol=1e-7)
    assert np.abs(approach.forces).max() > 1.0  # a feed-forward that matters
    # The independent route on the approach's law at 20 kHz, taken at the sent times.
    measured = np.asarray(admission.positions)  # as the controllers report them
    law = approach_plan(m.robot, m.limits, measured, plan.sample(0.0).pose, RATE)
    np.testing.assert_array_equal(plan_track(law, RATE).positions, approach.positions)
    dense = plan_track(law, DENSE_HZ)
    needed = track_forces(m.robot, dense.positions, dense.dt, HOME)
    step = round(DENSE_HZ / RATE)
    at = np.arange(n) * step
    at[-1] = len(dense) - 1  # the last set-point is the law's end
    # Where the acceleration steps (the law's knots) a centred difference averages the
    # two sides: the sent value is one side's. Those set-points are left out.
    knots = law.motion.knots
    near = np.abs(dense.plan_t[at][:, None] - knots[None, :]).min(axis=1) <= 2.5 / DENSE_HZ
    keep = ~near[:checked]
    assert keep.sum() > 0.8 * checked, keep.sum()
    gap = np.abs(approach.forces[:checked][keep] - needed.dynamic[at[:checked]][keep]).max()
    assert gap <= FEED_FORWARD_TOLERANCE, gap


@pytest.mark.parametrize(
    ("motors", "named"),
    [
        (HOME_MOTORS * 1.3, "no assembly"),  # the links cannot close
        (ROBOT.inverse_kinematics(HOME, mode=(-1, -1, -1), check=False), "IK mode (1, 1, 1)"),
    ],
    ids=["links_cannot_close", "other_ik_mode"],
)
def test_motors_that_form_no_pose_of_the_mode_are_refused(plan, motors, named) -> None:
    with pytest.raises(ExecutionRefusedError) as info:
        preflight(plan, ROBOT, LOW, np.asarray(motors), RATE, SafetyConfig(), True)
    (refusal,) = info.value.refusals
    assert refusal.check == "approach" and named in refusal.detail, refusal.detail


@pytest.mark.parametrize(
    ("pose", "named"),
    [
        # Tilted 40 degrees: holding it alone needs 11.4 N of a 6 N limit.
        (Pose(HOME.position, Rotation.from_euler("x", 40.0, degrees=True).as_matrix()),
         "force limit binds at s = 0 m"),
        # 0.21 m along x: motor 0 off the table by 15 mm, out of the work volume.
        # (Not raised to 0.2 m, the links vertical: the forward kinematics of those
        # motors does not hold that pose, and which of its roots the simulated
        # robot started from, one of undefined dynamics on one machine, came down
        # to the machine's rounding.)
        # The measured pose is the approach's waypoint 0, refused by itself.
        (Pose(np.array([0.21, 0.0, 0.12]), np.eye(3)),
         "waypoint 0: motor 0: table violated by 15 mm"),
    ],
    ids=["limit_cannot_hold_it", "outside_the_work_volume"],
)  # fmt: skip
def test_an_approach_the_planner_cannot_make_is_refused_and_nothing_moves(
    manager, plan, pose, named
) -> None:
    m, transports = manager(MODES["buffered"], ROBOT.inverse_kinematics(pose, check=False))
    with pytest.raises(ExecutionRefusedError) as info:
        m.start(plan, approach=True)
    (refusal,) = info.value.refusals
    assert refusal.check == "approach", refusal
    assert named in refusal.detail, refusal.detail
    for tr in transports:
        assert not set(tr.sent_ops()) & {"LSP", "SP", "RUN", "ENABLE"}
    assert m.running is None


@pytest.fixture(scope="module")
def jerky_plan() -> Plan:
    """A centimetre's move from ``NEAR_START`` under ``JERKY`` (jerk-limited, as it must be)."""
    goal = Pose(NEAR_START.position + np.array([-0.01, 0.0, 0.0]), NEAR_START.rotation)
    return plan_time_optimal(ROBOT, NEAR_START, goal, JERKY)


def test_under_a_jerk_limit_the_approach_is_jerk_limited_and_runs(manager, jerky_plan) -> None:
    m, transports = manager(MODES["buffered"], HOME_MOTORS, JERKY)
    admission = m.admit()
    approved = approve(jerky_plan, m.robot, m.limits, admission, approach=True)
    approach = approved.approach
    assert approach is not None and approved.approach_certificate is not None
    eid = m.launch(approved).execution_id
    st = m.wait(eid, TIMEOUT)
    assert st.state is ExecutionState.COMPLETED, st.detail
    n = len(approach)
    for i, tr in enumerate(transports):
        positions, _ = sent_setpoints(tr)
        np.testing.assert_allclose(positions[:n], approach.positions[:, i], atol=1e-7)
    # The law of what was sent: a jerk-limited plan, valid with its ends.
    measured = np.asarray(admission.positions)  # as the controllers report them
    law = approach_plan(m.robot, m.limits, measured, NEAR_START, RATE)
    np.testing.assert_array_equal(plan_track(law, RATE).positions, approach.positions)
    assert law.method == "optimal" and isinstance(law.law, JerkMotion), law.method
    validate(law, ROBOT, JERKY, goal=NEAR_START)  # at rest at the plan's start; raises if not
    # ... and from the measured motors (its start pose is their forward kinematics).
    np.testing.assert_allclose(law.motors[0], measured, atol=FK_TOLERANCE)
    # The motor jerk from the set-point positions alone at 20 kHz: a third difference over
    # dt^3 is the jerk averaged against a positive unit kernel, so it cannot overshoot the
    # true peak, and an acceleration step (what a jerk-free approach has) shows as a spike of
    # step / dt.
    dense = plan_track(law, DENSE_HZ)
    dt = dense.dt
    jerk = np.diff(dense.positions.reshape(len(dense), 6), n=3, axis=0) / dt**3
    peak = float(np.abs(jerk).max())
    assert peak <= JERKY.jerk * (1 + TOLERANCES["jerk"]), (peak, JERKY.jerk)
    assert peak >= 0.95 * JERKY.jerk, peak  # the limit binds: the check can fail
    # The same check fails the jerk-free approach to the same pose (its acceleration steps).
    free = plan_track(approach_plan(ROBOT, LOW, measured, NEAR_START, RATE), DENSE_HZ)
    steps = np.diff(free.positions.reshape(len(free), 6), n=3, axis=0) / dt**3
    assert float(np.abs(steps).max()) > 10 * JERKY.jerk


def test_a_jerk_limited_plans_approach_is_jerk_limited_under_cell_limits_without_one(
    manager, jerky_plan
) -> None:
    """The cell's limits set no jerk; the plan was made under one: the approach holds the
    plan's (before, a jerk-free path plan with acceleration steps, ~10x the limit)."""
    cell = Limits(force=JERKY.force)  # no jerk
    m, _ = manager(MODES["buffered"], HOME_MOTORS, cell)
    admission = m.admit()
    approved = approve(jerky_plan, m.robot, m.limits, admission, approach=True)
    assert approved.approach is not None
    measured = np.asarray(admission.positions)
    law = approach_plan(m.robot, cell.within(jerky_plan.limits), measured, NEAR_START, RATE)
    assert law.method == "optimal" and isinstance(law.law, JerkMotion), law.method
    np.testing.assert_array_equal(plan_track(law, RATE).positions, approved.approach.positions)
    dense = plan_track(law, DENSE_HZ)
    jerk = np.diff(dense.positions.reshape(len(dense), 6), n=3, axis=0) / dense.dt**3
    assert float(np.abs(jerk).max()) <= JERKY.jerk * (1 + TOLERANCES["jerk"])


class _SecondAssembly(Robot):
    """THE PAPER'S ROBOT WITH A MADE-UP SECOND ASSEMBLY (the rule under test, not the kinematics).

    Its forward kinematics adds ``extra`` to the real assemblies, and the inverse
    kinematics of ``extra`` gives back those of ``twin_of``: two poses of the mode in
    the work volume for the same motors, which the real robot shows nowhere around home
    (one on each of 300 random reachable poses), but which the motors alone could not
    tell apart if it did.
    """

    def __init__(self, extra: Pose, twin_of: Pose) -> None:
        super().__init__(ROBOT.params, ROBOT.mode)
        self._extra, self._twin_of = extra, twin_of

    def forward_kinematics(self, motors: np.ndarray) -> list[Pose]:
        return [*super().forward_kinematics(motors), self._extra]

    def solve_inverse(self, pose: Pose, mode=None):
        same = np.array_equal(pose.position, self._extra.position) and np.array_equal(
            pose.rotation, self._extra.rotation
        )
        return super().solve_inverse(self._twin_of if same else pose, mode)


@pytest.mark.parametrize(
    ("offset", "refused"), [(np.array([0.02, 0.0, 0.0]), True), (np.zeros(3), False)],
    ids=["another_pose", "a_repeated_root"],
)  # fmt: skip
def test_motors_that_hold_two_poses_of_the_mode_are_refused(plan, offset, refused) -> None:
    extra = Pose(HOME.position + offset, HOME.rotation)
    robot = _SecondAssembly(extra, HOME)
    if not refused:  # the same pose found twice is one assembly
        approach = approach_plan(robot, LOW, HOME_MOTORS, plan.sample(0.0).pose, RATE)
        assert validate(approach, ROBOT, LOW, start=HOME, goal=plan.sample(0.0).pose)
        return
    with pytest.raises(ExecutionRefusedError) as info:
        approach_plan(robot, LOW, HOME_MOTORS, plan.sample(0.0).pose, RATE)
    (refusal,) = info.value.refusals
    assert refusal.check == "approach", refusal
    assert "hold 2 poses of the robot's IK mode" in refusal.detail, refusal.detail
    assert "another 0.02 m from it" in refusal.detail, refusal.detail
