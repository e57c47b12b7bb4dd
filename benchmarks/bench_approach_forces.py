"""The forces an approach move needs, which nothing checks or feeds forward yet.

An approach (``hw_adapter.safety.preflight``, ``allow_approach``) is a ruckig
move of the six motor axes bounded by ``motor_acceleration_limit``: the
limit's acceleration, or ``force / (motor mass + total moving mass)``, which
ignores gravity and the coupling through the links; it is checked for
velocity and acceleration only and carries no force feed-forward. This script
samples such moves at 1 kHz, follows the platform along them (forward
kinematics tracked from the home pose), takes its twist from the motor
velocities (``J^-1``) and its acceleration by central differences, and
prints the motor forces the robot's inverse dynamics needs: the peak, its
dynamic part (what a feed-forward would carry; without it the drives' loops
build it from following error) and the force limit, for approaches from home
to the demo plan's ends and to ``--poses`` random poses around home.

    python benchmarks/bench_approach_forces.py [--poses 30]

Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.spatial.transform import Rotation

from hw_adapter.demo import DEMO_LIMITS, demo_plan
from planner.model.limits import Limits
from planner.model.pose import Pose
from planner.planning.motor_profiles import motor_acceleration_limit, move_motors
from planner.robot import Robot

DT = 1e-3


def approach_forces(
    robot: Robot, limits: Limits, start: Pose, target: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """The approach from ``start`` to motor centres ``target`` (3, 2): its duration (s),
    and the motor forces it needs and their static part, (N, 3, 2) N each."""
    motors = np.asarray(robot.inverse_kinematics(start)).reshape(3, 2)
    profile = move_motors(robot.params, limits, motors, target)
    t = np.arange(0.0, profile.duration, DT)
    p, v, _ = profile.at_time(t)
    poses, pose = [], start
    for k in range(len(t)):
        pose = robot.track_forward_kinematics(p[k], pose)
        poses.append(pose)
    twist = np.array(
        [np.linalg.solve(robot.jacobian(q), v[k].ravel()) for k, q in enumerate(poses)]
    )
    accel = np.gradient(twist, DT, axis=0)
    rest = np.zeros(6)
    force = np.array([robot.inverse_dynamics(q, twist[k], accel[k]) for k, q in enumerate(poses)])
    static = np.array([robot.inverse_dynamics(q, rest, rest) for q in poses])
    return profile.duration, force, static


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=30)
    args = ap.parse_args()
    robot = Robot.paper()
    home = robot.home_pose()
    plan = demo_plan()
    for name, limits in (("Limits() (the service's)", Limits()), ("DEMO_LIMITS", DEMO_LIMITS)):
        bound = motor_acceleration_limit(robot.params, limits)
        print(f"{name}: acceleration bound {bound:.2f} m/s^2, force limit {limits.force:.1f} N")
        for end, target in (("first", plan.motors[0]), ("last", plan.motors[-1])):
            duration, force, static = approach_forces(robot, limits, home, target)
            print(
                f"  home -> the demo plan's {end} set-point: {duration:.3f} s, peak force "
                f"{np.abs(force).max():.2f} N, of which dynamic "
                f"{np.abs(force - static).max():.2f} N"
            )
    rng = np.random.default_rng(1)
    peaks, dynamic = [], []
    for _ in range(args.poses):
        shift = rng.uniform(-1, 1, 3) * [0.06, 0.06, 0.02]
        turn = Rotation.from_euler("xyz", rng.uniform(-1, 1, 3) * np.radians([8, 8, 15]))
        goal = Pose(home.position + shift, turn.as_matrix() @ home.rotation)
        target = np.asarray(robot.inverse_kinematics(goal)).reshape(3, 2)
        _, force, static = approach_forces(robot, Limits(), home, target)
        peaks.append(np.abs(force).max())
        dynamic.append(np.abs(force - static).max())
    pk = np.array(peaks)
    print(
        f"{len(pk)} random approaches from home (Limits(); +-6 cm, +-8/8/15 deg): peak force "
        f"median {np.median(pk):.1f} N, max {pk.max():.1f} N (dynamic part median "
        f"{np.median(dynamic):.1f} N); beyond {Limits().force:.0f} N: {(pk > Limits().force).sum()}"
    )


if __name__ == "__main__":
    main()
