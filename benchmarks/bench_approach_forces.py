"""The approach move, old (ruckig in motor space) against new (a certified plan): its forces.

The former approach (until the approach became a plan) was a ruckig move of the
six motor axes bounded by ``motor_acceleration_limit`` (the limit's
acceleration, or ``force / (motor mass + total moving mass)``: no gravity, no
coupling through the links), checked for velocity and acceleration only. The
approach now (``hw_adapter.approach.approach_plan``, what ``preflight`` streams)
is the path planner's certified move from the measured pose to the plan's
start at rest.

For the same moves (from home to the demo plan's ends, and to ``--poses``
random poses around home, under the service's ``Limits()``, ``DEMO_LIMITS``
and a 6 N force limit where the robot's weight matters) this script prints,
for each: the duration, the peak motor force the move needs and its margin to
the limit, found the same way for both from the set-point positions alone
(``tests/support/motor_tracks.py``: forward kinematics tracked from home,
``J^-1`` of finite-differenced motor velocities, central differences, the
robot's inverse dynamics, at 10 kHz), and for the new one the certificate's
peak force ratio (continuous time).

    python benchmarks/bench_approach_forces.py [--poses 30]

Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hw_adapter.approach import approach_plan
from hw_adapter.demo import DEMO_LIMITS, demo_plan
from hw_adapter.safety import plan_track
from planner.model.limits import Limits
from planner.model.pose import Pose
from planner.plan.sampling import uniform_times
from planner.planning.motor_profiles import move_motors
from planner.robot import Robot
from tests.support.motor_tracks import track_forces

RATE_HZ = 10_000.0
"""Rate of the set-points both approaches are judged on, Hz."""


@dataclass(frozen=True)
class Move:
    """One approach: its duration (s), the peak force it needs (N) and, new, the certificate's."""

    duration: float
    peak: float
    certified: float | None = None


def old_approach(robot: Robot, limits: Limits, goal: Pose) -> Move:
    """The former ruckig approach from home to the motors of ``goal``."""
    home = robot.home_pose()
    start = np.asarray(robot.inverse_kinematics(home))
    profile = move_motors(robot.params, limits, start, robot.inverse_kinematics(goal))
    positions, _, _ = profile.at_time(uniform_times(profile.duration, RATE_HZ))
    needed = track_forces(robot, np.asarray(positions), 1.0 / RATE_HZ, home)
    return Move(profile.duration, float(np.abs(needed.force).max()))


def new_approach(robot: Robot, limits: Limits, goal: Pose) -> Move:
    """The certified approach from home to ``goal``, as ``preflight`` makes it."""
    home = robot.home_pose()
    start = np.asarray(robot.inverse_kinematics(home))
    plan = approach_plan(robot, limits, start, goal, RATE_HZ)
    track = plan_track(plan, RATE_HZ)
    needed = track_forces(robot, track.positions, track.dt, home)
    assert plan.certificate is not None
    ratio = plan.certificate.ratio("force").ratio
    return Move(track.duration, float(np.abs(needed.force).max()), ratio)


def random_goals(robot: Robot, n: int) -> list[Pose]:
    """``n`` poses around home (+-6 cm, +-2 cm in height, +-8/8/15 deg), seeded."""
    home = robot.home_pose()
    rng = np.random.default_rng(1)
    goals = []
    for _ in range(n):
        shift = rng.uniform(-1, 1, 3) * [0.06, 0.06, 0.02]
        turn = Rotation.from_euler("xyz", rng.uniform(-1, 1, 3) * np.radians([8, 8, 15]))
        goals.append(Pose(home.position + shift, turn.as_matrix() @ home.rotation))
    return goals


def line(name: str, limits: Limits, old: Move, new: Move) -> str:
    """One move, old against new."""
    f = limits.force
    return (
        f"  {name}: old {old.duration:.3f} s, needs {old.peak:.2f} N (margin {f - old.peak:+.3f} N)"
        f" | new {new.duration:.3f} s, needs {new.peak:.2f} N (margin {f - new.peak:+.3f} N), "
        f"certificate {new.certified:.4f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=30)
    args = ap.parse_args()
    robot = Robot.paper()
    plan = demo_plan()
    ends = {"first": plan.sample(0.0).pose, "last": plan.sample(plan.duration).pose}
    cases = (("Limits() (the service's)", Limits()), ("DEMO_LIMITS", DEMO_LIMITS),
             ("Limits(force=6)", Limits(force=6.0)))  # fmt: skip
    for name, limits in cases:
        print(f"{name}: force limit {limits.force:.1f} N")
        for end, goal in ends.items():
            old, new = old_approach(robot, limits, goal), new_approach(robot, limits, goal)
            print(line(f"home -> the demo plan's {end} pose", limits, old, new))
    goals = random_goals(robot, args.poses)
    for name, limits in (cases[0], cases[2]):
        olds = [old_approach(robot, limits, g) for g in goals]
        news = [new_approach(robot, limits, g) for g in goals]
        f = limits.force
        for label, moves in (("old", olds), ("new", news)):
            peak = np.array([m.peak for m in moves])
            duration = np.array([m.duration for m in moves])
            certified = [m.certified for m in moves if m.certified is not None]
            print(
                f"{len(goals)} random approaches from home, {name}, {label}: duration median "
                f"{np.median(duration):.3f} s (max {duration.max():.3f}), peak force median "
                f"{np.median(peak):.2f} N, max {peak.max():.3f} N (margin {f - peak.max():+.3f} N);"
                f" beyond {f:g} N: {(peak > f * 1.001).sum()}"
                + (f"; certificate max {max(certified):.4f}" if certified else "")
            )
        ratio = np.array([n.duration / o.duration for n, o in zip(news, olds, strict=True)])
        print(f"  new / old duration: median {np.median(ratio):.2f}, max {ratio.max():.2f}")


if __name__ == "__main__":
    main()
