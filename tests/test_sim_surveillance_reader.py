"""The state-vector reader on real OpenSky samples (read again with gzip and json alone to check
it), on CSV / Parquet / JSONL / column-oriented JSON copies of them (format tests), and on
corrupted and truncated copies (the error paths)."""

from __future__ import annotations

import csv
import datetime
import gzip
import json
import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from surveillance_samples import records, sample

from atm_common.units import FOOT, KNOT, MINUTE
from atm_sim.state_vectors import (
    MALFORMED,
    MISSING,
    OUT_OF_RANGE,
    RecordingError,
    TableSchema,
    read_state_vectors,
)

pytestmark = pytest.mark.unit

FIELDS = (
    "timestamp",
    "icao24",
    "callsign",
    "latitude",
    "longitude",
    "altitude",
    "groundspeed",
    "track",
    "vertical_rate",
)
REQUIRED = tuple(f for f in FIELDS if f != "callsign")


def subset(name: str, count: int) -> list[dict]:
    """The first ``count`` rows of a sample, with the reader's fields only."""
    return [{f: row.get(f) for f in FIELDS} for row in records(name)[:count]]


def write_csv(path, rows: list[dict], fields=FIELDS) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(fields), extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if row.get(k) is None else row[k] for k in fields})


def by_report(vectors) -> dict[tuple[str, float], tuple]:
    """(icao24, time) -> (lat, lon, altitude, east velocity, north velocity, vertical rate)."""
    return {
        (str(a), float(t)): values
        for a, t, *values in zip(
            vectors.icao24,
            vectors.time,
            vectors.latitude_deg,
            vectors.longitude_deg,
            vectors.altitude,
            vectors.east_velocity,
            vectors.north_velocity,
            vectors.vertical_rate,
        )
    }


@pytest.mark.slow
def test_the_switzerland_sample_reads_whole():
    """139,098 rows of 842 aircraft from 2018-08-01 05:00Z, every one usable, in SI: checked row by
    row against the plain JSON (feet, knots, degrees, ft/min converted by hand)."""
    vectors, report = read_state_vectors(sample("switzerland.json.gz"))
    rows = records("switzerland.json.gz")
    assert report.rows_read == len(rows) == 139_098
    assert report.usable == len(vectors) == len(rows) and report.bad_rows_total == 0
    assert len(vectors.aircraft()) == len({r["icao24"] for r in rows}) == 842
    assert vectors.start == min(r["timestamp"] for r in rows) / 1000.0
    start = datetime.datetime.fromtimestamp(vectors.start, tz=datetime.UTC)
    assert start.isoformat() == "2018-08-01T05:00:00+00:00"
    assert report.timestamp_unit == 1e-3
    table = by_report(vectors)
    for row in rows[::97]:
        lat, lon, altitude, east, north, climb = table[(row["icao24"], row["timestamp"] / 1000.0)]
        track = math.radians(row["track"])
        assert (lat, lon) == (row["latitude"], row["longitude"])
        assert altitude == pytest.approx(row["altitude"] * 0.3048, abs=1e-9)
        assert east == pytest.approx(row["groundspeed"] * 1852 / 3600 * math.sin(track), abs=1e-9)
        assert north == pytest.approx(row["groundspeed"] * 1852 / 3600 * math.cos(track), abs=1e-9)
        assert climb == pytest.approx(row["vertical_rate"] * 0.3048 / 60, abs=1e-12)
    assert np.all(np.diff(vectors.time[vectors.icao24 == vectors.icao24[0]]) > 0)


@pytest.mark.slow
def test_bad_rows_of_the_quickstart_sample_are_counted_by_reason():
    """Real gaps (position-only and velocity-only reports: missing fields), impossible altitudes
    (above 20 km) and rows on the ground are skipped, each counted as the plain JSON says."""
    vectors, report = read_state_vectors(sample("quickstart.json.gz"))
    rows = records("quickstart.json.gz")
    missing = [r for r in rows if any(r.get(f) is None for f in REQUIRED)]
    complete = [r for r in rows if all(r.get(f) is not None for f in REQUIRED)]
    impossible = [r for r in complete if r["altitude"] * FOOT > 20_000.0]
    grounded = [r for r in complete if r["altitude"] * FOOT <= 20_000.0 and r["onground"]]
    assert report.rows_read == len(rows)
    assert report.bad_rows == {MISSING: len(missing), OUT_OF_RANGE: len(impossible)}
    assert len(missing) > 50_000 and len(impossible) > 100
    assert report.on_ground == len(grounded) > 1000
    assert (
        report.usable == len(vectors) == len(rows) - len(missing) - len(impossible) - len(grounded)
    )
    assert np.all(vectors.altitude <= 20_000.0) and np.all(np.isfinite(vectors.east_velocity))


def test_column_oriented_json_reads_as_records():
    """noisy_spoofing and nice are pandas 'columns' JSON (column -> index -> value)."""
    for name in ("noisy_spoofing.json.gz", "nice.json.gz"):
        vectors, report = read_state_vectors(sample(name))
        rows = records(name)
        bad = sum(any(r.get(f) is None for f in REQUIRED) for r in rows)
        assert report.rows_read == len(rows) and report.bad_rows_total == bad
        assert len(vectors) == len(rows) - bad
        assert set(vectors.callsign) == {r["callsign"] for r in rows if r.get("callsign")}


@pytest.fixture(scope="module")
def reference():
    """The first 4,000 rows of the Switzerland sample, as dictionaries and as read from JSON."""
    return subset("switzerland.json.gz", 4000)


def read_reference(tmp_path, rows) -> dict:
    path = tmp_path / "reference.json"
    path.write_text(json.dumps(rows))
    return by_report(read_state_vectors(path)[0])


def test_csv_parquet_jsonl_and_columns_give_the_same_reports(tmp_path, reference):
    """The same rows written as CSV, CSV.gz, Parquet (typed UTC timestamps), JSON Lines and
    column-oriented JSON read into the same SI reports as the records JSON."""
    expected = read_reference(tmp_path, reference)
    write_csv(tmp_path / "copy.csv", reference)
    with open(tmp_path / "copy.csv", "rb") as source:
        (tmp_path / "copy.csv.gz").write_bytes(gzip.compress(source.read()))
    table = pa.Table.from_pylist(reference).set_column(
        0,
        "timestamp",
        pa.array([r["timestamp"] for r in reference], pa.int64()).cast(
            pa.timestamp("ms", tz="UTC")
        ),
    )
    pq.write_table(table, tmp_path / "copy.parquet")
    (tmp_path / "copy.jsonl").write_text("".join(json.dumps(r) + "\n" for r in reference))
    columns = {f: {str(i): r[f] for i, r in enumerate(reference)} for f in FIELDS}
    (tmp_path / "copy.json").write_text(json.dumps(columns))
    for name in ("copy.csv", "copy.csv.gz", "copy.parquet", "copy.jsonl", "copy.json"):
        vectors, report = read_state_vectors(tmp_path / name)
        assert report.rows_read == len(reference) and report.bad_rows_total == 0, name
        got = by_report(vectors)
        assert got.keys() == expected.keys(), name
        for key in list(expected)[::37]:
            assert got[key] == pytest.approx(expected[key], abs=1e-9), (name, key)


def test_iso_times_and_seconds_are_read_as_the_same_instants(tmp_path, reference):
    """Timestamps as ISO 8601 text (with and without offset) and as seconds give the same times."""
    rows = reference[:300]
    iso = [
        dict(
            r,
            timestamp=datetime.datetime.fromtimestamp(r["timestamp"] / 1000, tz=datetime.UTC)
            .isoformat()
            .replace("+00:00", "Z" if i % 2 else "+00:00"),
        )
        for i, r in enumerate(rows)
    ]
    seconds = [dict(r, timestamp=r["timestamp"] / 1000) for r in rows]
    times = []
    for name, table in (("iso.json", iso), ("seconds.json", seconds)):
        (tmp_path / name).write_text(json.dumps(table))
        times.append(np.sort(read_state_vectors(tmp_path / name)[0].time))
    assert np.array_equal(times[0], times[1])
    assert times[0][0] == min(r["timestamp"] for r in rows) / 1000


def test_opensky_preset_and_column_overrides(tmp_path, reference):
    """OpenSky's own columns and SI units (the preset), and a renamed column in metres (the
    overrides), read into the same reports."""
    expected = read_reference(tmp_path, reference)
    opensky = [
        {
            "time": r["timestamp"] // 1000,
            "icao24": r["icao24"],
            "callsign": r["callsign"],
            "lat": r["latitude"],
            "lon": r["longitude"],
            "baroaltitude": r["altitude"] * FOOT,
            "velocity": r["groundspeed"] * KNOT,
            "heading": r["track"],
            "vertrate": r["vertical_rate"] * FOOT / MINUTE,
        }
        for r in reference
    ]
    write_csv(tmp_path / "opensky.csv", opensky, fields=list(opensky[0]))
    vectors, _ = read_state_vectors(tmp_path / "opensky.csv", schema=TableSchema.preset("opensky"))
    got = by_report(vectors)
    for key in list(expected)[::41]:
        assert got[key] == pytest.approx(expected[key], abs=1e-6)

    renamed = [dict(r, alt_m=r["altitude"] * FOOT) for r in reference]
    write_csv(tmp_path / "renamed.csv", renamed, fields=[*FIELDS, "alt_m"])
    schema = TableSchema().with_overrides({"altitude": "alt_m"}, {"altitude": 1.0})
    got = by_report(read_state_vectors(tmp_path / "renamed.csv", schema=schema)[0])
    for key in list(expected)[::41]:
        assert got[key] == pytest.approx(expected[key], abs=1e-6)
    with pytest.raises(ValueError, match="unknown field"):
        TableSchema().with_overrides({"height": "x"})
    with pytest.raises(ValueError, match="unknown column preset"):
        TableSchema.preset("adsbx")


def test_an_icao24_of_digits_stays_text(tmp_path, reference):
    rows = [dict(r, icao24="010123") for r in reference[:50]]
    write_csv(tmp_path / "digits.csv", rows)
    assert set(read_state_vectors(tmp_path / "digits.csv")[0].icao24) == {"010123"}


def test_bad_csv_rows_are_skipped_and_counted(tmp_path, reference):
    """A non-numeric latitude and an empty altitude (missing), latitude 95 and 900 m/s
    (impossible), a row of too few fields (malformed) and a repeated report: six skipped, the
    rest kept."""
    rows = [dict(r) for r in reference[:200]]
    rows[10]["latitude"] = "north"
    rows[20]["altitude"] = None
    rows[30]["latitude"] = 95.0
    rows[40]["groundspeed"] = 900 / KNOT
    rows.insert(60, dict(rows[59]))
    write_csv(tmp_path / "bad.csv", rows)
    lines = (tmp_path / "bad.csv").read_text().splitlines()
    lines.insert(100, "1533101250000,4b1234,SWR1")
    (tmp_path / "bad.csv").write_text("\n".join(lines) + "\n")
    vectors, report = read_state_vectors(tmp_path / "bad.csv")
    assert report.rows_read == 202
    assert report.bad_rows == {MISSING: 2, OUT_OF_RANGE: 2, MALFORMED: 1}
    assert report.duplicates == 1
    assert len(vectors) == report.usable == 202 - 5 - 1


def cut(path, fraction: float, target):
    data = path.read_bytes()
    target.write_bytes(data[: int(len(data) * fraction)])
    return target


def test_truncated_and_corrupted_files_raise_clear_errors(tmp_path, reference):
    """Each of these raises RecordingError naming the file and what is wrong with it."""
    original = sample("noisy_spoofing.json.gz")
    truncated_gzip = cut(original, 0.5, tmp_path / "half.json.gz")
    corrupted_gzip = tmp_path / "flipped.json.gz"
    data = bytearray(original.read_bytes())
    data[len(data) // 2 : len(data) // 2 + 64] = bytes(64)
    corrupted_gzip.write_bytes(bytes(data))
    plain = tmp_path / "plain.json"
    plain.write_text(json.dumps(reference[:500]))
    truncated_json = cut(plain, 0.7, tmp_path / "cut.json")
    write_csv(tmp_path / "whole.csv", reference[:500])
    truncated_csv = cut(tmp_path / "whole.csv", 0.6, tmp_path / "cut.csv")
    pq.write_table(pa.Table.from_pylist(reference[:500]), tmp_path / "whole.parquet")
    truncated_parquet = cut(tmp_path / "whole.parquet", 0.8, tmp_path / "cut.parquet")
    (tmp_path / "whole.jsonl").write_text("".join(json.dumps(r) + "\n" for r in reference[:50]))
    truncated_jsonl = cut(tmp_path / "whole.jsonl", 0.75, tmp_path / "cut.jsonl")
    no_altitude = tmp_path / "no_altitude.csv"
    write_csv(no_altitude, reference[:20], fields=[f for f in FIELDS if f != "altitude"])
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    all_bad = tmp_path / "all_bad.json"
    all_bad.write_text(json.dumps([dict(r, latitude=None) for r in reference[:20]]))
    cases = [
        (truncated_gzip, "truncated gzip"),
        (corrupted_gzip, "corrupted gzip"),
        (truncated_json, "JSON ends early"),
        (truncated_csv, "truncated: the last row"),
        (truncated_parquet, "Parquet"),
        (truncated_jsonl, "truncated: its last line"),
        (no_altitude, "no column 'altitude'"),
        (empty, "empty file"),
        (all_bad, "no usable state vector"),
        (tmp_path / "absent.json", "cannot read"),
    ]
    for path, reason in cases:
        with pytest.raises(RecordingError, match=reason) as raised:
            read_state_vectors(path)
        assert str(path) in str(raised.value)
    with pytest.raises(RecordingError, match="cannot tell the format"):
        read_state_vectors(tmp_path / "traffic.txt")
