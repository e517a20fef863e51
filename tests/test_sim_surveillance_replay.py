"""The replay core on real tracks: interpolation checked against held-out reports, positions
against the independently reported ground speed, stale positions coasted then dropped, jumps
rejected (injected ones exactly, the real altitude spikes of a sample), airspeed through the
wind triangle, and wake category and type from OpenAP by ICAO type."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from surveillance_samples import records, sample

from atm_common.airspace import WakeCategory
from atm_common.geodesy import LocalTangentPlane
from atm_common.wind import PolynomialWind, WindModel
from atm_sim.aircraft_types import UNKNOWN_TYPE, aircraft_type, read_type_database
from atm_sim.replay import Replay, ReplaySettings, reject_outliers
from atm_sim.state_vectors import read_state_vectors

pytestmark = pytest.mark.unit

FRAME = LocalTangentPlane(46.8, 8.2, 0.0)


@pytest.fixture(scope="module")
def switzerland():
    """(reports, replay) of the Switzerland sample."""
    vectors, _ = read_state_vectors(sample("switzerland.json.gz"))
    return vectors, Replay(vectors, FRAME)


def clean_tracks(replay: Replay, reports: int = 60):
    """Tracks of at least ``reports`` reports 10 s apart throughout."""
    return [
        t for t in replay.tracks if len(t.times) >= reports and np.all(np.diff(t.times) == 10.0)
    ]


@pytest.mark.slow
def test_interpolation_matches_held_out_reports(switzerland):
    """Replayed from every other report (20 s apart), the positions at the reports left out are
    within 100 m (median) of where the aircraft reported itself, 50 times closer than holding the
    last position."""
    vectors, full = switzerland
    tracks = clean_tracks(full)
    assert len(tracks) > 300
    keep = np.zeros(len(vectors), bool)
    chosen = {t.icao24 for t in tracks}
    for icao24, rows in vectors.aircraft():
        if icao24 in chosen:
            keep[np.arange(rows.start, rows.stop)[::2]] = True
    thinned = Replay(vectors.select(keep), FRAME)
    held_out: dict[float, list[tuple]] = {}
    for track in tracks:
        for k in range(1, len(track.times) - 1, 2):
            held_out.setdefault(float(track.times[k]), []).append((track, k))
    errors, held = [], []
    for time in sorted(held_out):
        snapshot = thinned.snapshot(time)
        for track, k in held_out[time]:
            index = snapshot.icao24.index(track.icao24)
            assert not snapshot.coasting[index]
            errors.append(np.linalg.norm(snapshot.position[index, :2] - track.position[k, :2]))
            held.append(np.linalg.norm(track.position[k - 1, :2] - track.position[k, :2]))
            assert snapshot.position[index, 2] == pytest.approx(track.position[k, 2], abs=200.0)
    errors = np.array(errors)
    assert len(errors) > 10_000
    assert np.median(errors) < 100.0, np.median(errors)
    assert np.percentile(errors, 95) < 1000.0
    assert np.median(errors) < np.median(held) / 20


def test_positions_agree_with_the_reported_ground_velocity(switzerland):
    """ADS-B reports position and velocity separately: the displacement between reports 10 s apart
    in the map equals the map velocity (from ground speed and true track, meridian convergence
    included) to 0.5 % in speed and 0.5 deg in direction (medians)."""
    _, replay = switzerland
    relative, angles = [], []
    for track in replay.tracks:
        pairs = np.flatnonzero(track.joined[:-1] & (np.diff(track.times) == 10.0))
        step = (track.position[pairs + 1, :2] - track.position[pairs, :2]) / 10.0
        mean = 0.5 * (track.velocity[pairs, :2] + track.velocity[pairs + 1, :2])
        speed = np.linalg.norm(mean, axis=1)
        moving = speed > 50.0
        relative.append(np.linalg.norm(step[moving], axis=1) / speed[moving] - 1.0)
        turn = np.arctan2(step[moving, 1], step[moving, 0]) - np.arctan2(
            mean[moving, 1], mean[moving, 0]
        )
        angles.append(np.degrees(np.abs(np.angle(np.exp(1j * turn)))))
    relative, angles = np.concatenate(relative), np.concatenate(angles)
    assert relative.size > 100_000
    assert abs(np.median(relative)) < 0.005
    assert np.median(angles) < 0.5


def test_stale_positions_coast_then_drop(switzerland):
    """Past its last report an aircraft coasts on its last velocity for stale_timeout, then is
    dropped once; inside a long gap it coasts, is dropped, and enters again at its next report."""
    vectors, _ = switzerland
    settings = ReplaySettings(stale_timeout=30.0, max_gap=60.0)
    track = clean_tracks(switzerland[1], 120)[0]
    rows = vectors.icao24 == track.icao24
    gap_start, gap_end = track.times[40], track.times[40] + 300.0
    keep = ~rows | (vectors.time <= gap_start) | (vectors.time >= gap_end)
    replay = Replay(vectors.select(rows & keep), FRAME, settings)
    (gapped,) = replay.tracks
    assert not gapped.joined[40]

    def state(time):
        snapshot = replay.snapshot(time)
        return snapshot, (snapshot.icao24.index(track.icao24) if len(snapshot) else None)

    snapshot, index = state(gap_start - 5.0)
    entered = snapshot.entry_time[index]
    snapshot, index = state(gap_start + 25.0)
    assert snapshot.coasting[index]
    expected = gapped.position[40] + gapped.velocity[40] * 25.0
    assert np.allclose(snapshot.position[index], expected)
    assert np.linalg.norm(snapshot.position[index, :2] - gapped.position[40, :2]) == pytest.approx(
        25.0 * np.linalg.norm(gapped.velocity[40, :2])
    )
    snapshot, index = state(gap_start + 31.0)
    assert index is None and snapshot.dropped == [track.icao24] and replay.stale_drops == 1
    snapshot, index = state(gap_end + 1.0)
    assert index is not None and snapshot.entry_time[index] == gap_end + 1.0 != entered
    last = gapped.times[-1]
    assert state(last + 29.0)[0].coasting.tolist() == [True]
    assert len(state(last + 31.0)[0]) == 0 and replay.stale_drops == 2


def test_injected_jumps_are_rejected_exactly(switzerland):
    """A clean real track with a 30 km position spike, a 3 km altitude spike and a first report
    50 km off: exactly those three rejected; a jump that persists is the track again after
    ``reacquire`` reports, not interpolated across."""
    _, replay = switzerland
    track = clean_tracks(replay, 120)[1]
    times, position = track.times.copy(), track.position.copy()
    settings = ReplaySettings()
    accepted, breaks = reject_outliers(times, position, settings)
    assert accepted.all() and not breaks.any()
    position[0, 0] += 50_000.0
    position[20, 1] += 30_000.0
    position[50, 2] += 3_000.0
    position[80:, 0] += 40_000.0
    accepted, breaks = reject_outliers(times, position, settings)
    assert np.flatnonzero(~accepted).tolist() == [0, 20, 50]
    assert np.flatnonzero(breaks).tolist() == [80]


@pytest.mark.slow
def test_real_altitude_spikes_are_rejected():
    """The quickstart sample has single reports 2 km or more off both neighbours in altitude
    (a transponder decoding error, the neighbours agreeing): every one is rejected, and fewer
    than 0.1 % of the reports are rejected in all."""
    vectors, _ = read_state_vectors(sample("quickstart.json.gz"))
    replay = Replay(vectors, FRAME)
    kept = {(t.icao24, float(time)) for t in replay.tracks for time in t.times}  # accepted reports
    spikes = []
    for icao24, rows in vectors.aircraft():
        t, altitude = vectors.time[rows], vectors.altitude[rows]
        for i in range(1, len(t) - 1):
            if (
                abs(altitude[i] - altitude[i - 1]) > 2000.0
                and abs(altitude[i] - altitude[i + 1]) > 2000.0
                and abs(altitude[i + 1] - altitude[i - 1]) < 200.0
                and t[i + 1] - t[i - 1] <= 10.0
            ):
                spikes.append((icao24, float(t[i])))
    assert len(spikes) > 20
    assert not [s for s in spikes if s in kept]
    assert len(spikes) <= replay.outliers < 0.001 * len(vectors)
    assert replay.repeated_positions > 10_000  # OpenSky's last position stamped again


def test_no_wind_gives_ground_speed_and_track(switzerland):
    _, replay = switzerland
    snapshot = replay.snapshot(replay.start + 3600.0)
    ground = snapshot.ground_velocity
    assert not snapshot.wind_known and len(snapshot) > 10
    assert np.allclose(snapshot.true_airspeed, np.hypot(ground[:, 0], ground[:, 1]))
    assert np.allclose(snapshot.heading, np.arctan2(ground[:, 1], ground[:, 0]))


def test_airspeed_from_a_known_wind(switzerland):
    """The wind triangle: air velocity + wind = ground velocity for every aircraft; a 20 m/s tail
    wind along an aircraft's track takes exactly 20 m/s off its airspeed and leaves its heading;
    a wind field (WindModel) and the same uniform wind give the same airspeeds, and a field
    varying in space gives each aircraft the wind at its own position."""
    _, replay = switzerland
    time = replay.start + 3600.0
    calm = replay.snapshot(time)
    ground = calm.ground_velocity[:, :2]
    direction = ground[0] / np.linalg.norm(ground[0])
    wind = tuple(20.0 * direction)
    windy = replay.snapshot(time, uniform_wind=wind)
    air = windy.true_airspeed[:, None] * np.stack(
        [np.cos(windy.heading), np.sin(windy.heading)], axis=1
    )
    assert windy.wind_known
    assert np.allclose(air + np.array(wind), ground, atol=1e-9)
    assert windy.true_airspeed[0] == pytest.approx(np.linalg.norm(ground[0]) - 20.0)
    assert windy.heading[0] == pytest.approx(calm.heading[0])

    def field(east: list[float], north: list[float], degree: int) -> WindModel:
        return WindModel(
            origin=(0.0, 0.0),
            length_scale=100_000.0,
            domain=(-1e6, 1e6, -1e6, 1e6),
            keyframe_times=np.array([0.0]),
            keyframes=(PolynomialWind(degree, np.array(east), np.array(north)),),
            forecast_std=0.0,
            sigma=0.0,
            beta=0.0,
            sample_period=6.0,
        )

    same = replay.snapshot(time, wind=field([wind[0]], [wind[1]], 0))
    assert np.allclose(same.true_airspeed, windy.true_airspeed)
    # 10 m/s from the west plus 5 m/s more per 100 km east: u = x / 100 km.
    sheared = replay.snapshot(time, wind=field([10.0, 5.0, 0.0], [0.0, 0.0, 0.0], 1))
    local = np.stack([10.0 + 5.0 * sheared.position[:, 0] / 100_000.0, np.zeros(len(sheared))], 1)
    expected = np.hypot(*(ground - local).T)
    assert np.allclose(sheared.true_airspeed, expected)


# FAA Order JO 7110.65, Appendix A (the thesis's categories): super types count as HEAVY here.
KNOWN_CATEGORIES = {
    "A388": WakeCategory.HEAVY,
    "B744": WakeCategory.HEAVY,
    "B77W": WakeCategory.HEAVY,
    "A332": WakeCategory.HEAVY,
    "B763": WakeCategory.HEAVY,
    "B752": WakeCategory.B757,
    "A320": WakeCategory.LARGE,
    "B738": WakeCategory.LARGE,
    "E190": WakeCategory.LARGE,
    "CRJ9": WakeCategory.LARGE,
    "AT72": WakeCategory.LARGE,  # by OpenAP's synonym (E145)
    "C56X": WakeCategory.SMALL,  # by OpenAP's synonym (C550)
    "C525": WakeCategory.SMALL,
}


def test_wake_categories_of_known_types():
    for designator, category in KNOWN_CATEGORIES.items():
        kind = aircraft_type(designator.lower())
        assert kind.known and kind.icao_type == designator, designator
        assert kind.wake_category == category, (designator, kind)
    assert "synonym" in aircraft_type("AT72").source
    assert aircraft_type("A320").mass == pytest.approx(0.8 * 78_000.0)  # Airbus: MTOW 78 t
    for unknown in ("", "XXXX", "ZZZZ", "not a type"):
        kind = aircraft_type(unknown)
        assert not kind.known and kind.icao_type == UNKNOWN_TYPE
        assert kind.wake_category == WakeCategory.LARGE and kind.source == "default"


def test_types_from_a_typecode_column_or_an_aircraft_database(tmp_path, switzerland):
    """A table's typecode column, else OpenSky's aircraft database (icao24 -> typecode), names
    each aircraft's type; an aircraft in neither gets the default."""
    rows = list(records("switzerland.json.gz")[:3000])
    addresses = sorted({r["icao24"] for r in rows})[:3]
    database = tmp_path / "aircraftDatabase.csv"
    with open(database, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["icao24", "registration", "manufacturericao", "typecode", "model"])
        writer.writerow([addresses[0], "HB-JXA", "AIRBUS", "A320", "A320 214"])
        writer.writerow([addresses[1], "D-ABYA", "BOEING", "B748", "747-830"])
        writer.writerow(["abcdef", "N1", "", "", ""])
    assert read_type_database(database) == {addresses[0]: "A320", addresses[1]: "B748"}
    vectors, _ = switzerland
    chosen = np.isin(vectors.icao24, addresses)
    replay = Replay(vectors.select(chosen), FRAME, type_database=read_type_database(database))
    kinds = {t.icao24: t.aircraft_type for t in replay.tracks}
    assert kinds[addresses[0]].wake_category == WakeCategory.LARGE
    assert kinds[addresses[1]].wake_category == WakeCategory.HEAVY
    assert kinds[addresses[2]].icao_type == UNKNOWN_TYPE
    assert replay.types_unknown == 1

    typed = tmp_path / "typed.json"
    typed.write_text(
        json.dumps(
            [dict(r, typecode="b752" if r["icao24"] == addresses[2] else None) for r in rows]
        )
    )
    vectors, _ = read_state_vectors(typed)
    replay = Replay(vectors, FRAME)
    kinds = {t.icao24: t.aircraft_type for t in replay.tracks}
    assert kinds[addresses[2]].wake_category == WakeCategory.B757
    snapshot = replay.snapshot(float(vectors.time[vectors.icao24 == addresses[2]][5]))
    (state,) = [s for s in snapshot.aircraft_snapshots() if s.icao_type == "B752"]
    assert state.wake_category == int(WakeCategory.B757) and state.flight_mode == 7
    assert math.isfinite(state.mass) and state.route == ()


def test_settings_are_checked():
    with pytest.raises(ValueError, match="stale_timeout"):
        ReplaySettings(stale_timeout=-1.0)
    with pytest.raises(ValueError, match="reacquire"):
        ReplaySettings(reacquire=0)
