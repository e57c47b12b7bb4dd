"""The ``planar-robot`` command line: files written, their contents, the error path."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from api.cli import main
from planner import Limits, Payload, Robot, validate
from planner.plan.plan import Plan

FILES = ("cross_section.png", "top_view.png", "cross_section.csv", "volume.csv")


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    out = tmp_path_factory.mktemp("workspace")
    code = main(["workspace", "--out", str(out), "--resolution", "0.02"])
    return out, code


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_workspace_writes_every_file(run: tuple[Path, int]) -> None:
    out, code = run
    assert code == 0
    for name in (*FILES, "orientation_ranges.csv"):
        assert (out / name).stat().st_size > 0, name


@pytest.mark.parametrize("name", ["cross_section.png", "top_view.png"])
def test_pngs_are_non_trivial_images(run: tuple[Path, int], name: str) -> None:
    out, _ = run
    assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = imread(out / name)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 400
    rgb = img[..., :3]
    assert rgb.std() > 0.05  # not blank
    # The shaded region: a good share of clearly coloured (non-grey) pixels.
    saturation = rgb.max(axis=-1) - rgb.min(axis=-1)
    assert (saturation > 0.2).mean() > 0.02


def test_csvs_parse_and_agree(run: tuple[Path, int]) -> None:
    out, _ = run
    section = _rows(out / "cross_section.csv")
    assert {r["variant"] for r in section} == {"revolute_at_motor", "spherical_at_motor"}
    for r in section:
        assert float(r["y_m"]) == 0.0
        assert (r["reachable"] == "1") == (r["binding"] == "")
    assert any(r["reachable"] == "1" for r in section)

    volume = _rows(out / "volume.csv")
    total = {r["variant"]: float(r["volume_m3"]) for r in volume}
    for variant, v in total.items():
        areas = [float(r["area_m2"]) for r in volume if r["variant"] == variant]
        z = sorted({float(r["z_m"]) for r in volume})
        assert math.isclose(sum(areas) * (z[1] - z[0]), v, rel_tol=1e-6)
        assert 0.005 < v < 0.05  # m^3: a fraction of the table times 0.2 m

    ranges = _rows(out / "orientation_ranges.csv")
    assert len(ranges) == 2 * 3 * 3  # variants x axes x kinds of range
    for r in ranges:
        lo, hi = float(r["lower_deg"]), float(r["upper_deg"])
        assert lo <= 0 <= hi
        assert math.isclose(float(r["z_m"]), 0.2 * math.sin(math.radians(45)), abs_tol=1e-6)


def test_summary_is_printed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(
        [
            "workspace",
            "--out",
            str(tmp_path),
            "--resolution",
            "0.03",
            "--variant",
            "spherical_at_motor",
            "--rpy-deg",
            "5",
            "0",
            "30",
            "--z-min",
            "0.05",
            "--z-max",
            "0.2",
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "volume" in text and "rotation_about_z" in text and "spherical_at_motor" in text
    assert "revolute_at_motor" not in text
    z = np.array([float(r["z_m"]) for r in _rows(tmp_path / "volume.csv")])
    assert z.min() > 0.05 and z.max() < 0.2


@pytest.mark.parametrize(
    "argv",
    [
        ["workspace", "--resolution", "0"],
        ["workspace", "--resolution", "abc"],
        ["workspace", "--z-min", "0.2", "--z-max", "0.1"],
        ["workspace", "--variant", "delta"],
        ["workspace", "--rpy-deg", "1", "2"],
        ["frobnicate"],
        [],
    ],
)
def test_errors_are_one_line_with_exit_code_2(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    full = [*argv, "--out", str(tmp_path)] if argv and argv[0] == "workspace" else argv
    assert main(full) == 2
    err = capsys.readouterr().err
    assert err.startswith("planar-robot: error: ")
    assert err.count("\n") == 1 and "Traceback" not in err


def test_unwritable_output_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert main(["workspace", "--out", str(blocker / "sub"), "--resolution", "0.05"]) == 2
    assert "cannot create output directory" in capsys.readouterr().err


def test_help_exits_zero(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["workspace", "--help"]) == 0
    assert "--rpy-deg" in capsys.readouterr().out


def test_plan_command_writes_json_and_png(tmp_path: Path) -> None:
    code = main(
        ["plan", "--from", "-0.05", "0", "0.14", "0", "0", "0", "--to", "0.06", "0.03", "0.13",
         "0", "0", "20", "--out", str(tmp_path)]
    )  # fmt: skip
    assert code == 0
    plan = Plan.from_json((tmp_path / "plan.json").read_text())
    validate(plan, Robot.paper(), Limits())
    png = (tmp_path / "plan.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_plan_command_waypoint_file_and_errors(tmp_path: Path, capsys) -> None:
    wp = tmp_path / "wp.json"
    wp.write_text(
        json.dumps(
            [
                {"position": [-0.05, 0, 0.14], "rpy_deg": [0, 0, 0]},
                {"position": [0.0, 0.04, 0.15], "quaternion": [0, 0, 0, 1]},
                {"position": [0.05, 0, 0.14], "rpy_deg": [0, 5, 10]},
            ]
        )
    )
    assert main(["plan", "--waypoints", str(wp), "--out", str(tmp_path / "o")]) == 0
    assert main(["plan", "--from", "0", "0", "0.14", "0", "0", "0", "--to", "0.4", "0", "0.14",
                 "0", "0", "0", "--out", str(tmp_path)]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "table" in err and "waypoint 1" in err and "\n" == err[-1] and err.count("\n") == 1
    assert main(["plan", "--out", str(tmp_path)]) == 2


_GOAL = {"position": [0.05, 0.0, 0.13]}


@pytest.mark.parametrize(
    ("first", "message"),
    [
        ({"position": [0, 0, 0.13], "rpy": [0, 0, 30]},
         "pose 0: rpy: unknown member 'rpy'; did you mean 'rpy_deg'?"),
        ({"position": [0, 0, 0.13], "rpy_deg": [0, 0, 30], "quaternion": [0, 0, 0, 1]},
         "pose 0: Value error, give either quaternion or rpy_deg, not both"),
        ({"position": [0, 0, 0.13], "quaternion": [0, 0, 0, 2]},
         "pose 0: quaternion: quaternion is not unit length (|q| = 2.0)"),
        ({"position": [0, 0, 130]},
         "pose 0 position: positions are in metres: z = 130 m is far outside the robot's reach "
         "(if [0, 0, 130] is in mm, it is [0, 0, 0.13] m)"),
        ({"quaternion": [0, 0, 0, 1]}, "pose 0: position: Field required"),
        (_GOAL, "the start equals the goal: there is no motion to plan"),
    ],
)  # fmt: skip
def test_a_waypoint_file_is_checked_as_the_api_checks_waypoints(
    tmp_path: Path, capsys, first: dict, message: str
) -> None:
    """It ignored unknown members, took the quaternion of two orientations, normalised |q| = 2."""
    wp = tmp_path / "wp.json"
    wp.write_text(json.dumps([first, _GOAL]))
    assert main(["plan", "--waypoints", str(wp), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"{wp}: {message}" in err, err
    assert not (tmp_path / "o").exists()


def test_a_waypoint_file_pose_without_an_orientation_is_level(tmp_path: Path) -> None:
    """Over HTTP a position alone is a level pose; the file refused it ('needs a quaternion')."""
    wp = tmp_path / "wp.json"
    wp.write_text(json.dumps([{"position": [-0.05, 0.0, 0.13]}, _GOAL]))
    assert main(["plan", "--waypoints", str(wp), "--out", str(tmp_path / "o")]) == 0
    plan = Plan.from_json((tmp_path / "o" / "plan.json").read_text())
    np.testing.assert_array_equal(plan.rotations[0], np.eye(3))
    np.testing.assert_array_equal(plan.rotations[-1], np.eye(3))


def test_plan_command_carries_a_payload(tmp_path: Path, capsys) -> None:
    move = ["plan", "--from", "-0.1", "0", "0.12", "0", "0", "0", "--to", "0.1", "0", "0.12",
            "0", "0", "0"]  # fmt: skip
    assert main([*move, "--out", str(tmp_path / "empty")]) == 0
    loaded = [*move, "--payload-mass", "0.2", "--payload-com", "0", "0", "0.02"]
    inertia = ["--payload-inertia", "1e-4", "1e-4", "1.5e-4", "0", "0", "0"]
    assert main([*loaded, *inertia, "--out", str(tmp_path / "loaded")]) == 0
    assert "payload: 0.2 kg at [0.0, 0.0, 0.02] m in K" in capsys.readouterr().out
    empty = Plan.from_json((tmp_path / "empty" / "plan.json").read_text())
    plan = Plan.from_json((tmp_path / "loaded" / "plan.json").read_text())
    part = Payload(0.2, [0.0, 0.0, 0.02], np.diag([1e-4, 1e-4, 1.5e-4]))
    assert plan.params.payload == part and empty.params.payload is None
    validate(plan, Robot.paper().with_payload(part), Limits())
    assert plan.duration > 1.02 * empty.duration  # the heavier platform moves slower
    assert main([*move, "--payload-mass", "0", "--out", str(tmp_path / "x")]) == 2
    assert "payload.mass: must be positive" in capsys.readouterr().err
    assert main([*move, "--payload-com", "0", "0", "0.02", "--out", str(tmp_path / "x")]) == 2
    assert "need --payload-mass" in capsys.readouterr().err
    bad = ["--payload-inertia", "1e-4", "1e-4", "5e-4", "0", "0", "0"]
    assert main([*loaded, *bad, "--out", str(tmp_path / "x")]) == 2
    assert "triangle inequality" in capsys.readouterr().err


def test_plan_command_from_and_to_a_moving_state(tmp_path: Path, capsys) -> None:
    move = ["plan", "--from", "-0.1", "0", "0.12", "0", "0", "0", "--to", "0.1", "0", "0.12",
            "0", "0", "0"]  # fmt: skip
    out = tmp_path / "path"
    assert main([*move, "--start-speed", "0.3", "--end-speed", "0.2", "--out", str(out)]) == 0
    assert "from twist [0.3, 0.0, 0.0, 0.0, 0.0, 0.0]" in capsys.readouterr().out
    plan = Plan.from_json((out / "plan.json").read_text())
    np.testing.assert_allclose(plan.twists[[0, -1]], [[0.3, 0, 0, 0, 0, 0], [0.2, 0, 0, 0, 0, 0]],
                               atol=1e-12)  # fmt: skip
    assert main([*move, "--start-speed", "5", "--out", str(tmp_path / "x")]) == 2
    assert "above the largest feasible" in capsys.readouterr().err
    twist = ["--start-twist", "0.2", "0.1", "0", "0", "0", "0.4"]
    out = tmp_path / "optimal"
    assert main([*move, "--method", "optimal", *twist, "--out", str(out)]) == 0
    plan = Plan.from_json((out / "plan.json").read_text())
    assert plan.method == "optimal"
    np.testing.assert_allclose(plan.twists[0], [0.2, 0.1, 0, 0, 0, 0.4], atol=1e-12)
    validate(plan, Robot.paper(), Limits())
    capsys.readouterr()
    assert main([*move, *twist, "--out", str(tmp_path / "x")]) == 2
    assert "--start-twist is for --method optimal" in capsys.readouterr().err
    assert (
        main([*move, "--method", "optimal", "--end-speed", "0.1", "--out", str(tmp_path / "x")])
        == 2
    )
    assert "--end-speed is for --method path" in capsys.readouterr().err
    assert main([*move, "--start-speed", "-1", "--out", str(tmp_path / "x")]) == 2
    assert "must be a speed >= 0" in capsys.readouterr().err
