"""toppra is imported when a path is timed, not with the planner (planner.planning.toppra.forms).

Importing toppra imports ``matplotlib.pyplot``; the simulator process and the
adapter never time a path at their start, so they must not pay for it.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
_PROBE = """
import json, sys
import numpy as np
import planner, hw_adapter.sim.__main__, api.adapter
from planner import Limits, Pose, Robot, plan_path
before = [m for m in ("toppra", "matplotlib") if m in sys.modules]
robot = Robot.paper()
home = robot.home_pose()
goal = Pose(home.position + np.array([0.02, 0, 0]), home.rotation)
plan = plan_path(robot, [home, goal], Limits())
print(json.dumps({"before": before, "after": "toppra" in sys.modules, "method": plan.method}))
"""


def test_importing_the_planner_and_the_processes_leaves_toppra_unimported() -> None:
    out = subprocess.run(
        [sys.executable, "-c", _PROBE], cwd=ROOT, capture_output=True, text=True, check=True
    )
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    assert seen["before"] == []
    # The first path timed imports it, and plans as before.
    assert seen["after"] is True
    assert seen["method"] == "path"
