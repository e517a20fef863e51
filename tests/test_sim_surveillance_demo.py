"""``demo --replay``: the decision graph (reach_avoid) on recorded traffic, end to end: the replay
ends the run, the summary and the recording cover the recording's own time, and the pictures
draw the recorded tracks."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from ros_helpers import executable
from surveillance_samples import records, sample

from atm_bringup.pictures import Recording
from atm_bringup.pictures.traffic import render_traffic

pytestmark = pytest.mark.e2e

START = 1_533_099_600.0  # 2018-08-01 05:00:00Z


def test_demo_replays_a_recording_through_reach_avoid(tmp_path, small_probe_table):
    params = yaml.safe_load(
        (
            Path(get_package_share_directory("atm_bringup")) / "config" / "atm_params.yaml"
        ).read_text()
    )
    params["reach_avoid"]["ros__parameters"]["conflict_table"] = str(small_probe_table)
    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump(params))
    output = tmp_path / "run"
    demo = subprocess.run(
        [
            str(executable("atm_bringup", "demo")),
            "--replay",
            str(sample("switzerland.json.gz")),
            "--duration",
            "600",
            "--real-time-factor",
            "20",
            "--params-file",
            str(params_file),
            "--progress-period",
            "2",
            "--output",
            str(output),
        ],
        capture_output=True,
        text=True,
        timeout=900,
        env=dict(os.environ),
    )
    log = demo.stdout + demo.stderr
    assert demo.returncode == 0, log[-4000:]
    assert "started atm_sim surveillance_replay" in log and "started atm_sim simulator" not in log
    assert "exit codes: {'recorder': 0, 'reach_avoid': 0, 'surveillance_replay': 0}" in log

    summary = json.loads((output / "summary.json").read_text())
    assert summary["sim_start"] == "05:00:00" and summary["sim_end"] == "05:10:00"

    recording = Recording(output / "recording")
    try:
        (origin,) = [m for _, m in recording.messages("/frame_origin")]
        states = [m for _, m in recording.messages("/aircraft_states")]
        advisories = [m for _, m in recording.messages("/conflict_advisories")]
        commands = recording.messages("/aircraft_commands")
    finally:
        recording.close()
    rows = records("switzerland.json.gz")
    latitudes = [r["latitude"] for r in rows]
    assert origin.latitude == pytest.approx((min(latitudes) + max(latitudes)) / 2)
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in states]
    assert min(stamps) >= START and max(stamps) == START + 600.0
    assert len(states) > 500
    assert advisories and all(START <= m.header.stamp.sec <= START + 600 for m in advisories)
    assert not commands  # advisories only: recorded aircraft obey no commands
    flown = {a.callsign for m in states for a in m.aircraft}
    in_window = {
        r["callsign"].strip() for r in rows if START <= r["timestamp"] / 1000 <= START + 600
    }
    assert flown <= in_window and len(flown) >= 0.9 * len(in_window)

    drawing = render_traffic(output / "recording", tmp_path / "traffic.png")
    assert drawing is not None and set(drawing.aircraft) == flown
    assert drawing.origin == (origin.latitude, origin.longitude, origin.altitude)
    assert (output / "traffic.png").is_file() and (output / "conflicts.png").is_file()
