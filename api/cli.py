"""Command line ``planar-robot``: the composition root of the product.

The one module allowed to reach every layer: the planner (``plan``,
``workspace``, ``compare``) and the service (``serve``). Nothing imports it.

Each subcommand is a pair of functions: ``_add_<name>(subparsers)`` declares
its options and registers ``_run_<name>(args) -> int`` as its handler; a new
subcommand is one more pair and one line in :data:`_SUBCOMMANDS`.

Errors (bad options, invalid parameters, unreachable poses, files that cannot
be written) are reported as one line on stderr with exit status 2.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from api.errors import ProblemError
from api.poses import Reach, check_path
from api.schemas import PoseModel
from api.serve import GRACEFUL_SHUTDOWN_S, ServeConfigError, serve
from planner.errors import PlanarRobotError
from planner.model.limits import Limits
from planner.model.params import JointOrder
from planner.model.payload import Payload
from planner.model.pose import Pose, rotation_from_rpy
from planner.paper.comparison import compare, plot_forces, plot_max_forces, write_max_forces_csv
from planner.paper.stewart import LegInertia
from planner.plan.plot import plot_plan
from planner.planning.dispatch import METHODS, plan_waypoints
from planner.robot import Robot
from planner.workspace.export import (
    write_cross_section_csv,
    write_orientation_csv,
    write_volume_csv,
)
from planner.workspace.orientation import AngleRange, orientation_ranges
from planner.workspace.plot import plot_cross_sections, plot_top_views, top_view_heights
from planner.workspace.volume import cross_section, reachable_grid

__all__ = ["build_parser", "main"]

PROG = "planar-robot"
EXIT_USAGE = 2


class CliError(Exception):
    """A usage or run-time error reported as one line with exit status 2."""


class _Parser(argparse.ArgumentParser):
    """ArgumentParser that raises :class:`CliError` instead of printing usage and exiting."""

    def error(self, message: str):  # type: ignore[override]
        raise CliError(message)


# workspace --------------------------------------------------------------------


def _add_workspace(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "workspace",
        help="work volume, Fig. 11 cross-section and orientation ranges",
        description=(
            "Compute the reachable positions of the platform centre K* for a fixed "
            "platform orientation (grid, volume, x-z cross-section at y = 0 as in the "
            "paper's Fig. 11) and the orientation ranges at the home position; write "
            "PNG figures and CSV tables to --out and print a summary."
        ),
    )
    p.add_argument(
        "--variant",
        choices=[*(o.value for o in JointOrder), "both"],
        default="both",
        help="joint order (default: both)",
    )
    p.add_argument("--out", type=Path, default=Path("build/workspace"), help="output directory")
    p.add_argument(
        "--resolution", type=float, default=0.005, help="grid cell size, m (default 0.005)"
    )
    p.add_argument("--z-min", type=float, default=0.0, help="lowest height sampled, m")
    p.add_argument(
        "--z-max", type=float, default=None, help="highest height sampled, m (default l + r)"
    )
    p.add_argument(
        "--rpy-deg",
        type=float,
        nargs=3,
        default=(0.0, 0.0, 0.0),
        metavar=("R", "P", "Y"),
        help="platform orientation for the grid: rotations about N's x, y, z, deg "
        "(R = Rz(Y) Ry(P) Rx(R); note the paper calls the z rotation 'roll')",
    )
    p.set_defaults(handler=_run_workspace)


def _run_workspace(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    if not (math.isfinite(args.resolution) and args.resolution > 0):
        raise CliError(f"--resolution must be a positive length in m, got {args.resolution}")
    if not all(math.isfinite(v) for v in args.rpy_deg):
        raise CliError(f"--rpy-deg must be finite, got {args.rpy_deg}")
    variants = [o.value for o in JointOrder] if args.variant == "both" else [args.variant]
    robots = [Robot.paper(v) for v in variants]
    params = robots[0].params
    z_max = params.link_length + params.platform_radius if args.z_max is None else args.z_max
    z_range = (args.z_min, z_max)
    if not z_range[0] < z_range[1]:
        raise CliError(f"--z-min ({args.z_min}) must be below --z-max ({z_max})")
    rotation = rotation_from_rpy(np.radians(args.rpy_deg))

    out: Path = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create output directory {out}: {exc.strerror}") from None

    grids = [
        reachable_grid(r, rotation=rotation, z_range=z_range, resolution=args.resolution)
        for r in robots
    ]
    sections = [
        cross_section(r, rotation=rotation, z_range=z_range, resolution=args.resolution)
        for r in robots
    ]
    ranges = [orientation_ranges(r) for r in robots]
    try:
        plot_cross_sections(sections, params, out / "cross_section.png")
        plot_top_views(grids, top_view_heights(grids[0]), params, out / "top_view.png")
        write_cross_section_csv(sections, out / "cross_section.csv")
        write_volume_csv(grids, out / "volume.csv")
        write_orientation_csv(ranges, out / "orientation_ranges.csv")
    except OSError as exc:
        raise CliError(f"cannot write to {out}: {exc.strerror or exc}") from None
    elapsed = time.perf_counter() - start

    print(
        f"work volume of K*, platform rpy {tuple(args.rpy_deg)} deg, "
        f"{args.resolution * 1e3:g} mm grid"
    )
    for g, s in zip(grids, sections, strict=True):
        e = g.extents
        print(
            f"  {g.variant:<20} volume {g.volume * 1e3:7.3f} dm^3 ({g.volume:.5f} m^3);"
            f" x {_mm(e.x)}, y {_mm(e.y)}, z {_mm(e.z)} mm;"
            f" section y=0: {s.area * 1e4:.0f} cm^2"
        )
    print("orientation ranges at the home position (deg; lower .. upper = span):")
    for o in ranges:
        print(f"  {o.variant}")
        for ax in o.axes:
            print(
                f"    {ax.name:<17} reachable {_span(ax.reachable)};"
                f" between singular points {_span(ax.between_singular)};"
                f" reachable and non-singular {_span(ax.reachable_nonsingular)}"
            )
    print(f"wrote {out}/ in {elapsed:.2f} s")
    return 0


def _mm(pair: tuple[float, float]) -> str:
    return f"[{pair[0] * 1e3:.0f}, {pair[1] * 1e3:.0f}]"


def _span(r: AngleRange) -> str:
    if r.full_turn:
        return "full turn"
    lo, hi = r.degrees()
    return f"{lo:.1f} .. {hi:.1f} = {hi - lo:.1f} ({r.lower_cause}/{r.upper_cause})"


# compare ----------------------------------------------------------------------


def _add_compare(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "compare",
        help="actuator forces of the planar robots and the Stewart platforms (Fig. 8)",
        description=(
            "Run the paper's section 5.2 comparison: a 0.2 m translation along x at "
            "0.2 m/s and an 80 deg rotation about z at 80 deg/s (cosine ramps at both "
            "ends), for the planar robot in both joint orders and the 3-3 and 3-6 "
            "Stewart platforms of the same size; write force-vs-time PNGs, a bar chart "
            "and max_forces.csv to --out and print the table of maximum forces."
        ),
    )
    p.add_argument("--out", type=Path, default=Path("build/compare"), help="output directory")
    p.add_argument(
        "--ramp", type=float, default=0.1, help="duration of each cosine ramp, s (default 0.1)"
    )
    p.add_argument(
        "--leg-mass",
        type=float,
        default=0.0,
        help="mass of each Stewart leg, kg, as two uniform rods of half the home leg "
        "length (default 0: massless legs)",
    )
    p.set_defaults(handler=_run_compare)


def _run_compare(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    if not (math.isfinite(args.ramp) and 0 < args.ramp <= 1.0):
        raise CliError(f"--ramp must be a duration in (0, 1] s, got {args.ramp}")
    if not (math.isfinite(args.leg_mass) and args.leg_mass >= 0):
        raise CliError(f"--leg-mass must be a non-negative mass in kg, got {args.leg_mass}")
    legs = None
    if args.leg_mass > 0:
        legs = LegInertia.rods(args.leg_mass, 0.5 * Robot.paper().params.link_length)
    out: Path = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create output directory {out}: {exc.strerror}") from None
    result = compare(ramp=args.ramp, leg_inertia=legs)
    rows = result.table()
    try:
        for traj in result.trajectories:
            plot_forces(result, traj.name, out / f"forces_{traj.name}.png")
        plot_max_forces(result, out / "max_forces.png")
        write_max_forces_csv(rows, out / "max_forces.csv")
    except OSError as exc:
        raise CliError(f"cannot write to {out}: {exc.strerror or exc}") from None
    elapsed = time.perf_counter() - start

    legs_text = "massless legs" if legs is None else f"legs of {args.leg_mass:g} kg"
    print(f"maximum |actuator force|, N (cosine ramps {args.ramp:g} s; Stewart {legs_text})")
    for traj in result.trajectories:
        print(f"  {traj.description}")
        for name in result.robots:
            run = result.of(name, traj.name)
            per = " ".join(f"{v:5.2f}" for v in run.max_abs)
            line = f"    {name:<27} {per}   max {run.overall:5.2f}"
            mags = run.max_motor_magnitude
            if mags is not None:
                line += f"   |f| per motor {' '.join(f'{v:5.2f}' for v in mags)}"
            print(line)
    print("  (planar: motor axes m0x m0y m1x m1y m2x m2y; Stewart: legs 0-5)")
    print(f"wrote {out}/ in {elapsed:.2f} s")
    return 0


# serve ------------------------------------------------------------------------


def _add_serve(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "serve",
        help="run the planning service (HTTP API, plan store, planning workers)",
        description=(
            "Serve the planning API with uvicorn: apply the store's migrations, start "
            "the planning worker processes and listen (loopback by default). Settings "
            "come from PLANAR_* environment variables and --settings; without a "
            "configured token one is generated and printed in the log."
        ),
    )
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="TCP port (default 8000)")
    p.add_argument("--workers", type=int, default=1, help="uvicorn worker processes (default 1)")
    p.add_argument(
        "--database-url",
        default=None,
        help="plan store, sqlite:///FILE or postgresql+psycopg://... "
        "(default PLANAR_DATABASE_URL or sqlite:///planar-robot.sqlite3)",
    )
    p.add_argument(
        "--settings", type=Path, default=None, help="settings file, TOML or JSON (PLANAR_* names)"
    )
    p.add_argument(
        "--log-level",
        choices=["critical", "error", "warning", "info", "debug"],
        default="info",
        help="log level (default info)",
    )
    p.add_argument(
        "--graceful-shutdown-s",
        type=float,
        default=GRACEFUL_SHUTDOWN_S,
        metavar="S",
        help="once stopped (Ctrl-C, SIGTERM), how long requests in flight may take to finish, s; "
        f"any motion stops at once, first (default {GRACEFUL_SHUTDOWN_S:g})",
    )
    p.set_defaults(handler=_run_serve)


def _run_serve(args: argparse.Namespace) -> int:
    if not 0 < args.port < 65536:
        raise CliError(f"--port must be in 1..65535, got {args.port}")
    if args.workers < 1:
        raise CliError(f"--workers must be at least 1, got {args.workers}")
    if not args.graceful_shutdown_s >= 0:
        raise CliError(f"--graceful-shutdown-s must be at least 0, got {args.graceful_shutdown_s}")
    if args.settings is not None and not args.settings.is_file():
        raise CliError(f"settings file {args.settings} does not exist")
    try:
        serve(
            host=args.host,
            port=args.port,
            workers=args.workers,
            database_url=args.database_url,
            settings_file=args.settings,
            log_level=args.log_level,
            graceful_shutdown_s=args.graceful_shutdown_s,
        )
    except ServeConfigError as exc:
        raise CliError(str(exc)) from None
    return 0


# plan -------------------------------------------------------------------------


def _add_plan(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "plan",
        help="plan a time-optimal motion and write its JSON and a PNG",
        description=(
            "Plan the fastest motion from one pose to another (or through the poses of "
            "a waypoint file) within the motor limits; write plan.json and plan.png "
            "(motor paths on the table, forces and velocities against their limits)."
        ),
    )
    pose = {"nargs": 6, "type": float, "metavar": ("X", "Y", "Z", "R", "P", "YAW")}
    p.add_argument("--from", dest="start", help="start: position m, rpy deg", **pose)
    p.add_argument("--to", dest="goal", help="goal: position m, rpy deg", **pose)
    p.add_argument(
        "--waypoints",
        type=Path,
        help='JSON list of poses {"position": [x, y, z], "rpy_deg": [r, p, y]} '
        'or {"position": ..., "quaternion": [x, y, z, w]}, or level with neither; '
        "checked as the HTTP API checks its waypoints (position in m, unit quaternion)",
    )
    p.add_argument("--method", choices=METHODS, default="path")
    p.add_argument("--variant", choices=[o.value for o in JointOrder], default="revolute_at_motor")
    p.add_argument("--force", type=float, default=13.0, help="force limit per axis, N")
    p.add_argument("--velocity", type=float, default=1.0, help="velocity limit per axis, m/s")
    p.add_argument("--acceleration", type=float, help="acceleration limit per axis, m/s^2")
    p.add_argument("--jerk", type=float, help="jerk limit per axis, m/s^3")
    p.add_argument("--payload-mass", type=float, metavar="KG", help="mass the platform carries, kg")
    p.add_argument(
        "--payload-com",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        help="the payload's centre of mass in the platform frame K, from K*, m (default K*)",
    )
    p.add_argument(
        "--payload-inertia",
        nargs=6,
        type=float,
        metavar=("IXX", "IYY", "IZZ", "IXY", "IXZ", "IYZ"),
        help="the payload's inertia about its centre of mass, in K, kg m^2 (default: a point mass)",
    )
    p.add_argument(
        "--start-speed",
        type=float,
        default=0.0,
        metavar="M_S",
        help='method "path": path speed ds/dt at the start, m/s of the path parameter (metres '
        "plus the platform radius times radians along a straight path); default at rest",
    )
    p.add_argument(
        "--end-speed", type=float, default=0.0, metavar="M_S", help="the same at the goal"
    )
    twist = {"nargs": 6, "type": float, "metavar": ("VX", "VY", "VZ", "WX", "WY", "WZ")}
    p.add_argument(
        "--start-twist",
        help='method "optimal": the platform\'s twist at the start, m/s and rad/s in N '
        "(default at rest)",
        **twist,
    )
    p.add_argument("--end-twist", help="the same at the goal", **twist)
    p.add_argument("--out", type=Path, default=Path("build/plan"), help="output directory")
    p.set_defaults(handler=_run_plan)


def _payload_of(args: argparse.Namespace) -> Payload | None:
    """The ``--payload-*`` options as a :class:`Payload` (None without ``--payload-mass``)."""
    if args.payload_mass is None:
        if args.payload_com is not None or args.payload_inertia is not None:
            raise CliError("--payload-com and --payload-inertia need --payload-mass")
        return None
    com = [0.0, 0.0, 0.0] if args.payload_com is None else args.payload_com
    if args.payload_inertia is None:
        return Payload(args.payload_mass, com)
    ixx, iyy, izz, ixy, ixz, iyz = args.payload_inertia
    inertia = [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]
    return Payload(args.payload_mass, com, inertia)


def _waypoints_from_file(path: Path, robot: Robot) -> list[Pose]:
    """The poses of a ``--waypoints`` file, by the HTTP API's rules for its waypoints.

    Each pose is a :class:`~api.schemas.PoseModel` (unknown members refused
    naming the closest known one, a unit quaternion or ``rpy_deg`` but not
    both, level with neither); a position that cannot be in metres is refused
    as :func:`api.poses.Reach.misread` says; coincident consecutive poses as
    :func:`api.poses.check_path` says.
    """
    try:
        items = json.loads(path.read_text())
    except OSError as exc:
        raise CliError(f"cannot read {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise CliError(f"{path} is not JSON: {exc}") from None
    if not isinstance(items, list) or len(items) < 2:
        raise CliError(f"{path} must hold a list of at least two poses")
    reach = Reach.of(robot)
    poses = []
    for i, item in enumerate(items):
        try:
            model = PoseModel.model_validate(item)
        except ValidationError as exc:
            why = "; ".join(
                ".".join(str(part) for part in e["loc"]) + ": " + e["msg"] if e["loc"] else e["msg"]
                for e in exc.errors()
            )
            raise CliError(f"{path}: pose {i}: {why}") from None
        misread = reach.misread(model.position)
        if misread is not None:
            raise CliError(f"{path}: pose {i} position: {misread}")
        try:
            poses.append(model.to_pose())
        except PlanarRobotError as exc:
            raise CliError(f"{path}: pose {i}: {exc}") from None
    try:
        check_path(Pose.stack(poses), "")
    except ProblemError as exc:
        raise CliError(f"{path}: {exc.problem['errors'][0]['detail']}") from None
    return poses


def _run_plan(args: argparse.Namespace) -> int:
    payload = _payload_of(args)
    robot = Robot.paper(args.variant).with_payload(payload)
    if args.waypoints is not None:
        waypoints = _waypoints_from_file(args.waypoints, robot)
    elif args.start is not None and args.goal is not None:
        waypoints = [
            Pose.from_rpy(np.array(v[:3]), np.radians(v[3:])) for v in (args.start, args.goal)
        ]
    else:
        raise CliError("give --from and --to, or --waypoints")
    limits = Limits(
        force=args.force, velocity=args.velocity, acceleration=args.acceleration, jerk=args.jerk
    )
    for flag, value in (("--start-speed", args.start_speed), ("--end-speed", args.end_speed)):
        if not (np.isfinite(value) and value >= 0):
            raise CliError(f"{flag} must be a speed >= 0 in m/s, got {value}")
        if value and args.method != "path":
            raise CliError(f"{flag} is for --method path (--method optimal takes --start-twist)")
    for flag, value in (("--start-twist", args.start_twist), ("--end-twist", args.end_twist)):
        if value is not None and args.method != "optimal":
            raise CliError(f"{flag} is for --method optimal (--method path takes --start-speed)")
    plan = plan_waypoints(
        robot,
        waypoints,
        limits,
        args.method,
        start_speed=args.start_speed,
        end_speed=args.end_speed,
        start_twist=None if args.start_twist is None else np.array(args.start_twist),
        end_twist=None if args.end_twist is None else np.array(args.end_twist),
    )
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "plan.json").write_text(plan.to_json())
        plot_plan(plan, args.out / "plan.png", limits)
    except OSError as exc:
        raise CliError(f"cannot write to {args.out}: {exc.strerror or exc}") from None
    cert = plan.certificate
    print(f"{plan.method} plan: {plan.duration:.4f} s, {len(plan.times)} samples")
    if payload is not None:
        print(f"  payload: {payload.mass:g} kg at {payload.com.tolist()} m in K")
    if args.start_speed or args.end_speed or args.start_twist or args.end_twist:
        first, last = plan.twists[0].round(6).tolist(), plan.twists[-1].round(6).tolist()
        print(f"  from twist {first} to {last} (m/s, rad/s in N)")
    if cert is not None:
        print(f"  binding: {cert.binding}")
        for r in cert.ratios:
            print(f"  {r.name:<20} {r.ratio * 100:7.2f} % at t = {r.time:.4f} s ({r.axis})")
    if "optimal_failure" in plan.stats:
        print(f"  optimal planner failed: {plan.stats['optimal_failure']}")
    print(f"wrote {args.out}/plan.json and plan.png")
    return 0


_SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    _add_plan,
    _add_workspace,
    _add_compare,
    _add_serve,
)


def build_parser() -> argparse.ArgumentParser:
    """The ``planar-robot`` parser with every subcommand registered."""
    parser = _Parser(prog=PROG, description="Planning for the planarly actuated parallel robot.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in _SUBCOMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` when omitted.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(None if argv is None else [str(a) for a in argv])
        return int(args.handler(args))
    except SystemExit as exc:  # --help, --version
        return int(exc.code or 0) if not isinstance(exc.code, str) else EXIT_USAGE
    except (CliError, PlanarRobotError) as exc:
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:
        # The reader of our output went away (``| head``): not an error of ours.
        sys.stderr = open(os.devnull, "w")
        return 0


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
