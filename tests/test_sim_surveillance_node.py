"""The surveillance_replay node on a real recording: /clock from the recording's UTC time, states
in the map frame as pyproj's topocentric pipeline puts the reports, the frame origin latched,
counts on /diagnostics, exit 0 at the end and 2 (FATAL) on a truncated file."""

from __future__ import annotations

import csv
import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from pyproj import Transformer
from ros_helpers import Listener, NodeProcess, latest_status, set_parameters, wait_for
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import NavSatFix
from surveillance_samples import records, sample

from atm_common.ros_common import LATCHED
from atm_msgs.msg import AircraftStateArray

pytestmark = pytest.mark.node

START = 1_533_099_600.0  # 2018-08-01 05:00:00Z, the Switzerland sample's first report
ORIGIN = (46.8, 8.2, 500.0)
STATUS = "atm_sim: surveillance_replay"
KNOT = 1852.0 / 3600.0


def seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def listen(name: str) -> Listener:
    listener = Listener(name)
    listener.subscribe(Clock, "/clock", 100)
    listener.subscribe(AircraftStateArray, "/aircraft_states", 1000)
    listener.subscribe(NavSatFix, "/frame_origin", LATCHED)
    listener.subscribe(DiagnosticArray, "/diagnostics", 200)
    return listener


def test_replay_of_a_real_recording(tmp_path):
    """Held, the node stands at 05:00:00Z; released, each report of the recording is in the states
    at its own time where pyproj's topocentric pipeline puts it (x, y at the origin's height,
    z = altitude - 500 m), with its ground speed and track; /diagnostics counts what the listener
    saw; the node ends with the requested two minutes and exits 0."""
    listener = listen("replay_listener")
    process = NodeProcess(
        "atm_sim",
        "surveillance_replay",
        {
            "file": str(sample("switzerland.json.gz")),
            "origin": f"[{ORIGIN[0]}, {ORIGIN[1]}, {ORIGIN[2]}]",
            "real_time_factor": 10.0,
            "duration": 120.0,
            "hold": True,
        },
        tmp_path / "replay.log",
    )
    try:
        listener.wait_for(
            lambda: len(listener.received("/aircraft_states")) >= 2, 120, "held states"
        )
        assert {seconds(c.clock) for c in listener.received("/clock")} == {START}
        assert {seconds(m.header.stamp) for m in listener.received("/aircraft_states")} == {START}
        listener.wait_for(lambda: listener.received("/frame_origin"), 30, "the latched origin")
        (origin,) = listener.received("/frame_origin")
        assert (origin.latitude, origin.longitude, origin.altitude) == ORIGIN
        assert origin.header.frame_id == "map" and seconds(origin.header.stamp) == START
        set_parameters(listener, "surveillance_replay", hold=False)
        wait_for(lambda: not process.running(), 300, "the replay to end")
    finally:
        code = process.stop()
        listener.close()
    assert code == 0, process.output()[-3000:]
    assert "finished: replayed 120 s" in process.output()

    clock = [seconds(c.clock) for c in listener.received("/clock")]
    assert clock[0] == START and clock[-1] == START + 120.0 and clock == sorted(clock)
    states = {seconds(m.header.stamp): m for m in listener.received("/aircraft_states")}
    assert set(states) >= {START + 10.0 * k for k in range(1, 12)}

    topocentric = Transformer.from_pipeline(
        "+proj=pipeline +step +proj=cart +ellps=WGS84 +step +proj=topocentric +ellps=WGS84 "
        f"+lat_0={ORIGIN[0]} +lon_0={ORIGIN[1]} +h_0={ORIGIN[2]}"
    )
    rows = [r for r in records("switzerland.json.gz") if r["timestamp"] <= (START + 130) * 1000]
    by_callsign: dict[str, list[dict]] = {}
    for row in sorted(rows, key=lambda r: r["timestamp"]):
        by_callsign.setdefault(row["callsign"].strip(), []).append(row)
    checked = 0
    for stamp in (START + 10.0 * k for k in range(1, 12)):
        for aircraft in states[stamp].aircraft:
            reports = by_callsign[aircraft.callsign]
            now = [i for i, r in enumerate(reports) if r["timestamp"] == stamp * 1000]
            if not now or now[0] == 0:
                continue
            row, previous = reports[now[0]], reports[now[0] - 1]
            if (row["latitude"], row["longitude"]) == (
                previous["latitude"],
                previous["longitude"],
            ):
                continue  # a repeated position: left out, interpolated over
            x, y, _ = topocentric.transform(row["longitude"], row["latitude"], ORIGIN[2])
            assert aircraft.position.x == pytest.approx(x, abs=0.01)
            assert aircraft.position.y == pytest.approx(y, abs=0.01)
            assert aircraft.position.z == pytest.approx(row["altitude"] * 0.3048 - ORIGIN[2])
            speed = math.hypot(aircraft.ground_velocity.x, aircraft.ground_velocity.y)
            assert speed == pytest.approx(row["groundspeed"] * KNOT, rel=0.005)
            yaw = math.radians(90.0 - row["track"])  # within the meridian convergence (< 2 deg)
            turn = math.remainder(aircraft.heading - yaw, 2 * math.pi)
            assert abs(turn) < math.radians(2.0)
            assert aircraft.true_airspeed == pytest.approx(speed)  # no wind known
            assert aircraft.icao_type == "ZZZZ" and aircraft.flight_mode == 7
            checked += 1
    assert checked > 40

    status = latest_status(listener, STATUS)
    assert status["ready"] == "true"
    assert status["rows_read"] == str(len(records("switzerland.json.gz"))) == "139098"
    assert status["bad_rows"] == "0"
    assert status["airspeed_source"].startswith("no wind")
    assert status["frame_origin"] == "46.8000000, 8.2000000, 500.00"
    # Diagnostics against the states the listener received at the same sim time.
    ordered = [states[t] for t in sorted(states)]
    drops = 0
    matched = 0
    for before, after in zip(ordered, ordered[1:]):
        drops += len({a.callsign for a in before.aircraft} - {a.callsign for a in after.aircraft})
        for array in listener.received("/diagnostics"):
            if seconds(array.header.stamp) != seconds(after.header.stamp):
                continue
            for entry in array.status:
                if entry.name == STATUS:
                    values = {pair.key: pair.value for pair in entry.values}
                    assert values["aircraft_live"] == str(len(after.aircraft))
                    assert values["stale_drops"] == str(drops)
                    matched += 1
    assert matched >= 3


def test_bad_rows_are_counted_on_diagnostics_and_the_recording_played_to_its_end(tmp_path):
    """A CSV of quickstart's aircraft with impossible altitudes and ten more (real gaps: missing
    fields) replays with its bad rows counted as the plain JSON says (WARN), its airspeeds from
    the known wind given (air velocity + wind = ground velocity), and exits 0 once its last
    report is stale."""
    everything = records("quickstart.json.gz")
    fields = [
        "timestamp",
        "icao24",
        "callsign",
        "latitude",
        "longitude",
        "altitude",
        "groundspeed",
        "track",
        "vertical_rate",
        "onground",
    ]
    required = [f for f in fields if f not in ("callsign", "onground")]

    def impossible_altitude(row: dict) -> bool:
        complete = all(row.get(f) is not None for f in required)
        return complete and row["altitude"] * 0.3048 > 20_000.0

    chosen = {r["icao24"] for r in everything if impossible_altitude(r)}
    chosen |= set(sorted({r["icao24"] for r in everything})[:10])
    rows = [r for r in everything if r["icao24"] in chosen]
    path = tmp_path / "quickstart.csv"
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(fields)
        for row in rows:
            writer.writerow(["" if row.get(f) is None else row[f] for f in fields])
    missing = sum(any(r.get(f) is None for f in required) for r in rows)
    impossible = sum(impossible_altitude(r) for r in rows)
    last = max(r["timestamp"] for r in rows) / 1000.0
    listener = listen("replay_bad_rows_listener")
    process = NodeProcess(
        "atm_sim",
        "surveillance_replay",
        {"file": str(path), "real_time_factor": 0.0, "hold": True, "wind": "[10.0, -5.0]"},
        tmp_path / "replay.log",
    )
    try:
        listener.wait_for(lambda: latest_status(listener, STATUS), 120, "the replay's status")
        status = latest_status(listener, STATUS)
        assert status["bad_rows"] == str(missing + impossible)
        assert status["bad_rows_missing_field"] == str(missing)
        assert status["bad_rows_impossible_value"] == str(impossible)
        assert missing > 1000 and impossible > 0
        levels = {
            s.level
            for a in listener.received("/diagnostics")
            for s in a.status
            if s.name == STATUS
        }
        assert levels == {DiagnosticStatus.WARN}
        assert status["airspeed_source"] == "the wind parameter"
        set_parameters(listener, "surveillance_replay", hold=False)
        wait_for(lambda: not process.running(), 300, "the replay to end")
    finally:
        code = process.stop()
        listener.close()
    assert code == 0, process.output()[-3000:]
    clock = [seconds(c.clock) for c in listener.received("/clock")]
    assert clock[-1] == pytest.approx(last + 30.0)  # the last report and stale_timeout
    flown = [a for m in listener.received("/aircraft_states") for a in m.aircraft]
    assert len(flown) > 100
    for aircraft in flown:
        air_east = aircraft.true_airspeed * math.cos(aircraft.heading)
        air_north = aircraft.true_airspeed * math.sin(aircraft.heading)
        assert air_east + 10.0 == pytest.approx(aircraft.ground_velocity.x, abs=1e-6)
        assert air_north - 5.0 == pytest.approx(aircraft.ground_velocity.y, abs=1e-6)


def test_a_truncated_recording_is_fatal(tmp_path):
    """Half a gzip file: one FATAL line naming it, exit code 2; a missing file the same."""
    data = sample("switzerland.json.gz").read_bytes()
    truncated = tmp_path / "switzerland.json.gz"
    truncated.write_bytes(data[: len(data) // 2])
    for path, reason in ((truncated, "truncated gzip"), (tmp_path / "none.json", "cannot read")):
        process = NodeProcess(
            "atm_sim", "surveillance_replay", {"file": str(path)}, tmp_path / f"{path.name}.log"
        )
        wait_for(lambda p=process: not p.running(), 120, "the node to exit")
        code = process.stop()
        output = process.output()
        assert code == 2, output
        assert "FATAL" in output and reason in output and str(path) in output
