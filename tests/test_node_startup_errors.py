"""A node given an out-of-range or mistyped start-up parameter exits with one FATAL line naming it,
code 2.

Each node declares its parameters with ranges; rclpy refuses an override outside them
while the node is constructed. That must end the process as a bad scenario file does - one
FATAL line, exit code 2 - not through a Python traceback.
"""

from __future__ import annotations

import subprocess

import pytest
from ros_helpers import executable, ros_args

pytestmark = pytest.mark.node

CASES = [
    ("atm_sim", "simulator", {"real_time_factor": -3.0}, "real_time_factor"),
    ("atm_reach", "reach_avoid", {"tick_period": 0.0}, "tick_period"),
    ("atm_reach", "reach_avoid", {"alert_threshold": 0.001, "resume_threshold": 0.5}, "alert_off"),
    ("atm_reach", "reach_avoid", {"weather_shape": "[2000, 2000, 400]"}, "weather_shape"),
    ("atm_reach", "reach_avoid", {"weather_shape": "[0, 0, 0]"}, "weather_shape"),
    (
        "atm_reach",
        "reach_avoid",
        {"weather_box": "[-460000.0, -660000.0, -250000.0, -150000.0]"},
        "weather_box",
    ),
    (
        "atm_reach",
        "reach_avoid",
        {"weather_target": "[0.0, 1000.0, 0.0, 1000.0]"},
        "weather_target",
    ),
    ("atm_sim", "simulator", {"seed": -1}, "seed"),
    ("atm_runway", "runway_manager", {"replan_period": -1.0}, "replan_period"),
    (
        "atm_trajectory",
        "trajectory_planner",
        {"samples_per_mode": 1, "warm_up": False},
        "samples_per_mode",
    ),
    ("atm_trajectory", "trajectory_planner", {"lead_time": "soon", "warm_up": False}, "lead_time"),
]


@pytest.mark.parametrize(
    "package, name, parameters, named", CASES, ids=[f"{c[1]}-{'-'.join(c[2])}" for c in CASES]
)
def test_bad_start_up_parameter_is_one_fatal_line_and_exit_code_2(
    package, name, parameters, named
):
    run = subprocess.run(
        [str(executable(package, name)), *ros_args(parameters)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    output = run.stdout + run.stderr
    assert run.returncode == 2, output[-2000:]
    assert "Traceback" not in output, output[-2000:]
    fatal = [line for line in output.splitlines() if "FATAL" in line]
    assert len(fatal) == 1 and named in fatal[0], output[-2000:]
