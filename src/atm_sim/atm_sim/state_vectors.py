"""Recorded ADS-B state vectors: OpenSky / ``traffic``-style tables read into SI arrays.

A recording is a table of surveillance reports, one row per aircraft and time, in one of
the open formats these tools write:

* ``csv`` (also ``.csv.gz``): a header row and comma-separated rows (pyarrow's reader);
* ``json`` / ``json.gz``: a pandas-style table, either records (a list of row objects,
  ``orient="records"``) or columns (an object of columns, each a list or an object of
  index -> value, ``orient="columns"``); ``jsonl`` (also ``.jsonl.gz``): one row object a line;
* ``parquet``: a Parquet table (pyarrow).

Columns (names configurable, :class:`TableSchema`): ``timestamp`` (seconds, milliseconds,
microseconds or nanoseconds since the Unix epoch, told apart by magnitude unless the unit is
given; or an ISO 8601 text; or a Parquet/Arrow timestamp), ``icao24``, ``callsign``,
``latitude`` and ``longitude`` [deg, WGS-84], ``altitude`` (barometric [ft]),
``groundspeed`` [kt], ``track`` (true track [deg], clockwise from north), ``vertical_rate``
[ft/min]; optional ``typecode`` (ICAO aircraft type designator) and ``onground``. The
``opensky`` preset reads OpenSky's own state-vector tables (``time``, ``lat``, ``lon``,
``baroaltitude`` [m], ``velocity`` [m/s], ``heading`` [deg], ``vertrate`` [m/s]).

Everything is converted to SI at once: times [s since the epoch, UTC], altitudes [m],
velocities [m/s] as local east/north components, vertical rates [m/s].

Failure modes: a row with a missing or non-numeric field, or a value outside
:class:`RowLimits` (an impossible position, altitude or speed), is skipped and counted by
reason in :class:`ReadReport`; so are rows on the ground (when the table says so) and repeated
reports of one aircraft at one time (the first is kept). A file that cannot be read as a whole
- corrupted or truncated compression, JSON that does not parse, a CSV whose last row is cut
short, a Parquet file without its footer, a required column missing, no usable row at all -
raises :class:`RecordingError` naming the file and the reason.

Numpy, pyarrow, json and gzip only; no ROS.
"""

from __future__ import annotations

import datetime
import gzip
import json
import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from atm_common.units import FOOT, KNOT, MINUTE

#: Formats and the file-name endings that select them when the format is "auto".
FORMATS = ("csv", "json", "jsonl", "parquet")
SUFFIXES = {
    ".csv": "csv",
    ".csv.gz": "csv",
    ".json": "json",
    ".json.gz": "json",
    ".jsonl": "jsonl",
    ".jsonl.gz": "jsonl",
    ".ndjson": "jsonl",
    ".parquet": "parquet",
    ".pq": "parquet",
}
#: Fields every row needs, in the order of :class:`TableSchema`.
REQUIRED = (
    "timestamp",
    "icao24",
    "latitude",
    "longitude",
    "altitude",
    "groundspeed",
    "track",
    "vertical_rate",
)
OPTIONAL = ("callsign", "typecode", "onground")
#: Reasons a row is skipped (ReadReport.bad_rows keys).
MISSING = "missing field"
OUT_OF_RANGE = "impossible value"
MALFORMED = "malformed row"


class RecordingError(ValueError):
    """A recording that cannot be read as a whole (corrupted, truncated, wrong columns)."""


@dataclass(frozen=True)
class TableSchema:
    """Where each field is in the table and the SI value of its unit.

    Attributes:
        timestamp ... onground: column names; "" for an optional column the table lacks.
        timestamp_unit: [s] per unit of a numeric timestamp; 0 = inferred from the magnitude of
            the first valid value (s, ms, us or ns since the epoch: 1e9 s is 2001).
        altitude_unit: [m] per unit (FOOT for feet).
        groundspeed_unit: [m/s] per unit (KNOT for knots).
        track_unit: [rad] per unit (pi/180 for degrees).
        vertical_rate_unit: [m/s] per unit (FOOT / MINUTE for ft/min).
    """

    timestamp: str = "timestamp"
    icao24: str = "icao24"
    callsign: str = "callsign"
    latitude: str = "latitude"
    longitude: str = "longitude"
    altitude: str = "altitude"
    groundspeed: str = "groundspeed"
    track: str = "track"
    vertical_rate: str = "vertical_rate"
    typecode: str = "typecode"
    onground: str = "onground"
    timestamp_unit: float = 0.0
    altitude_unit: float = FOOT
    groundspeed_unit: float = KNOT
    track_unit: float = math.pi / 180.0
    vertical_rate_unit: float = FOOT / MINUTE

    def __post_init__(self) -> None:
        for name in REQUIRED:
            if not getattr(self, name):
                raise ValueError(f"column of {name!r} must be named")
        for name in ("altitude_unit", "groundspeed_unit", "track_unit", "vertical_rate_unit"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        if not (math.isfinite(self.timestamp_unit) and self.timestamp_unit >= 0):
            raise ValueError(f"timestamp_unit must be >= 0, got {self.timestamp_unit}")

    @classmethod
    def preset(cls, name: str) -> TableSchema:
        """``traffic`` (the default: traffic/pandas exports, feet and knots) or ``opensky``
        (OpenSky's state-vector tables: SI units, its own column names).

        Raises:
            ValueError: an unknown preset.
        """
        if name == "traffic":
            return cls()
        if name == "opensky":
            return cls(
                timestamp="time",
                latitude="lat",
                longitude="lon",
                altitude="baroaltitude",
                groundspeed="velocity",
                track="heading",
                vertical_rate="vertrate",
                typecode="",
                altitude_unit=1.0,
                groundspeed_unit=1.0,
                vertical_rate_unit=1.0,
                timestamp_unit=1.0,
            )
        raise ValueError(f"unknown column preset {name!r} (traffic, opensky)")

    def with_overrides(
        self, columns: Mapping[str, str] | None = None, units: Mapping[str, float] | None = None
    ) -> TableSchema:
        """This schema with some column names (field -> column) and unit factors
        (``<field>_unit`` or field -> SI factor) replaced.

        Raises:
            ValueError: an unknown field name, or a value the schema refuses.
        """
        names = {f.name for f in fields(self)}
        changes: dict[str, object] = {}
        for key, column in (columns or {}).items():
            if key not in REQUIRED + OPTIONAL:
                raise ValueError(
                    f"unknown field {key!r} in the column map ({', '.join(REQUIRED + OPTIONAL)})"
                )
            changes[key] = str(column)
        for key, factor in (units or {}).items():
            name = key if key.endswith("_unit") else f"{key}_unit"
            if name not in names:
                raise ValueError(f"no unit factor for {key!r}")
            changes[name] = float(factor)
        return replace(self, **changes)  # type: ignore[arg-type]


@dataclass(frozen=True)
class RowLimits:
    """The values a report can possibly have; rows outside are skipped as impossible.

    Attributes:
        min_altitude, max_altitude: barometric altitude [m] (-1,000 m is a very high pressure
            at the Dead Sea; 20,000 m is above any civil ceiling).
        max_groundspeed: [m/s] (400 m/s, 778 kt: no airliner flies faster over the ground).
        max_vertical_rate: magnitude [m/s] (150 m/s, about 30,000 ft/min).
        earliest, latest: timestamps [s since the epoch] (1990 to 2100).
    """

    min_altitude: float = -1_000.0
    max_altitude: float = 20_000.0
    max_groundspeed: float = 400.0
    max_vertical_rate: float = 150.0
    earliest: float = 631_152_000.0
    latest: float = 4_102_444_800.0


@dataclass(frozen=True)
class StateVectors:
    """The usable reports of a recording, sorted by aircraft (icao24), then time.

    Attributes (each of shape (n,)):
        time: [s since the Unix epoch, UTC].
        icao24: ICAO 24-bit address, lower-case hex text.
        callsign: as reported, stripped ("" when the table has none for the row).
        typecode: ICAO type designator, upper case ("" unknown).
        latitude_deg, longitude_deg: WGS-84 [deg].
        altitude: barometric altitude [m].
        east_velocity, north_velocity: ground velocity in the aircraft's local east and north
            axes [m/s] (from ground speed and true track).
        vertical_rate: [m/s], positive climbing.
    """

    time: np.ndarray
    icao24: np.ndarray
    callsign: np.ndarray
    typecode: np.ndarray
    latitude_deg: np.ndarray
    longitude_deg: np.ndarray
    altitude: np.ndarray
    east_velocity: np.ndarray
    north_velocity: np.ndarray
    vertical_rate: np.ndarray

    def __len__(self) -> int:
        return int(self.time.shape[0])

    @property
    def start(self) -> float:
        """First report time [s since the epoch]."""
        return float(self.time.min())

    @property
    def end(self) -> float:
        """Last report time [s since the epoch]."""
        return float(self.time.max())

    def aircraft(self) -> list[tuple[str, slice]]:
        """(icao24, the slice of its reports) for every aircraft, in icao24 order."""
        if len(self) == 0:
            return []
        breaks = np.flatnonzero(self.icao24[1:] != self.icao24[:-1]) + 1
        starts = np.concatenate([[0], breaks])
        stops = np.concatenate([breaks, [len(self)]])
        return [(str(self.icao24[a]), slice(int(a), int(b))) for a, b in zip(starts, stops)]

    def select(self, mask: np.ndarray) -> StateVectors:
        """The reports where ``mask`` (n,) holds, order kept."""
        return StateVectors(**{f.name: getattr(self, f.name)[mask] for f in fields(self)})


@dataclass
class ReadReport:
    """What reading a recording found.

    Attributes:
        path, format: the file and the format it was read as.
        rows_read: rows in the table (bad ones included).
        bad_rows: reason -> rows skipped (MISSING, OUT_OF_RANGE, MALFORMED).
        on_ground: rows skipped because the table marks them on the ground.
        duplicates: repeated reports of one aircraft at one time, skipped.
        usable: rows kept.
        timestamp_unit: [s] per unit of the numeric timestamps (0 for text or typed times).
    """

    path: str
    format: str
    rows_read: int = 0
    bad_rows: dict[str, int] = field(default_factory=dict)
    on_ground: int = 0
    duplicates: int = 0
    usable: int = 0
    timestamp_unit: float = 0.0

    @property
    def bad_rows_total(self) -> int:
        return int(sum(self.bad_rows.values()))

    def summary(self) -> str:
        """One line: rows read, kept, and skipped by reason."""
        reasons = ", ".join(f"{count} {reason}" for reason, count in self.bad_rows.items())
        return (
            f"{self.rows_read} rows read ({self.format}), {self.usable} usable, "
            f"{self.bad_rows_total} bad{f' ({reasons})' if reasons else ''}, "
            f"{self.on_ground} on the ground, {self.duplicates} repeated"
        )


# --------------------------------------------------------------------------- formats
def detect_format(path: Path | str) -> str:
    """The format that a file name's ending selects.

    Raises:
        RecordingError: no known ending.
    """
    name = Path(path).name.lower()
    for suffix in sorted(SUFFIXES, key=len, reverse=True):
        if name.endswith(suffix):
            return SUFFIXES[suffix]
    raise RecordingError(
        f"{path}: cannot tell the format from the file name; name it with one of "
        f"{', '.join(SUFFIXES)} or give the format ({', '.join(FORMATS)})"
    )


def _read_bytes(path: Path) -> bytes:
    """The file's bytes, decompressed if it is gzip (by its magic number)."""
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise RecordingError(f"{path}: cannot read: {error.strerror or error}") from None
    if raw[:2] != b"\x1f\x8b":
        return raw
    try:
        return gzip.decompress(raw)
    except EOFError:
        raise RecordingError(
            f"{path}: truncated gzip stream (the file ends before the end-of-stream marker)"
        ) from None
    except (gzip.BadGzipFile, zlib.error) as error:
        raise RecordingError(f"{path}: corrupted gzip stream: {error}") from None


def _json_columns(path: Path, data: bytes) -> tuple[dict[str, list], int]:
    """A pandas-style JSON table (records or columns) -> (column name -> values, malformed
    rows)."""
    try:
        document = json.loads(data)
    except UnicodeDecodeError as error:
        raise RecordingError(f"{path}: not UTF-8 text ({error.reason})") from None
    except json.JSONDecodeError as error:
        where = "ends early" if error.pos >= len(data.rstrip()) else "is corrupted"
        raise RecordingError(
            f"{path}: JSON {where} (line {error.lineno}, column {error.colno}: {error.msg})"
        ) from None
    if isinstance(document, list):
        return _records_to_columns(document)
    if isinstance(document, dict) and all(isinstance(v, (dict, list)) for v in document.values()):
        columns: dict[str, list] = {}
        index: list | None = None
        for name, values in document.items():
            if isinstance(values, dict):
                if index is None:
                    index = list(values.keys())
                columns[name] = [values.get(key) for key in index]
            else:
                columns[name] = list(values)
        lengths = {len(v) for v in columns.values()}
        if len(lengths) > 1:
            raise RecordingError(f"{path}: JSON columns of different lengths {sorted(lengths)}")
        return columns, 0
    raise RecordingError(f"{path}: JSON is neither a list of row objects nor an object of columns")


def _records_to_columns(records: list) -> tuple[dict[str, list], int]:
    """Row objects -> (column name -> values, rows that are not objects)."""
    rows = [record for record in records if isinstance(record, dict)]
    names: dict[str, None] = {}
    for row in rows:
        if len(row) > len(names) or not names:
            names.update(dict.fromkeys(row))
    return {name: [row.get(name) for row in rows] for name in names}, len(records) - len(rows)


def _jsonl_columns(path: Path, data: bytes) -> tuple[dict[str, list], int]:
    """One JSON object a line; an unparsable line is a malformed row, unless it is the last line
    and the file does not end with a newline (then the file is truncated)."""
    lines = data.split(b"\n")
    records: list = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except (json.JSONDecodeError, UnicodeDecodeError):
            if number == len(lines):
                raise RecordingError(
                    f"{path}: truncated: its last line ({number}) is not a complete JSON object"
                ) from None
            records.append(None)
    return _records_to_columns(records)


def _arrow_columns(table) -> dict[str, object]:
    return {name: table.column(name) for name in table.column_names}


def _csv_columns(
    path: Path, data: bytes, text_columns: tuple[str, ...]
) -> tuple[dict[str, object], int]:
    """A CSV table -> (column name -> pyarrow column, rows with the wrong number of fields).

    ``text_columns`` are read as text whatever they look like (an icao24 of digits only)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    if not data.strip():
        raise RecordingError(f"{path}: empty file")
    malformed: list[str] = []

    def invalid(row) -> str:
        malformed.append(row.text)
        return "skip"

    text_lines = data.rstrip(b"\r\n").split(b"\n")
    header_fields = len(next(iter(_split_csv_line(text_lines[0]))))
    if not data.endswith(b"\n") and len(text_lines) > 1:
        last_fields = len(next(iter(_split_csv_line(text_lines[-1]))))
        if last_fields < header_fields:
            raise RecordingError(
                f"{path}: truncated: the last row has {last_fields} of {header_fields} fields "
                "and no line end"
            )
    try:
        table = pacsv.read_csv(
            pa.BufferReader(data),
            parse_options=pacsv.ParseOptions(invalid_row_handler=invalid),
            convert_options=pacsv.ConvertOptions(
                column_types={name: pa.string() for name in text_columns if name},
                strings_can_be_null=True,
            ),
        )
    except (pa.ArrowInvalid, pa.ArrowTypeError) as error:
        raise RecordingError(f"{path}: not a readable CSV table: {error}") from None
    return _arrow_columns(table), len(malformed)


def _split_csv_line(line: bytes):
    import csv

    return csv.reader([line.decode("utf-8", errors="replace")])


def _parquet_columns(path: Path, data: bytes) -> tuple[dict[str, object], int]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(pa.BufferReader(data))
    except (pa.ArrowInvalid, pa.ArrowException, OSError) as error:
        reason = "truncated or corrupted" if data[-4:] != b"PAR1" else "corrupted"
        raise RecordingError(f"{path}: {reason} Parquet file: {error}") from None
    return _arrow_columns(table), 0


# --------------------------------------------------------------------------- columns
def _is_arrow(values) -> bool:
    return type(values).__module__.startswith("pyarrow")


def _numeric(values) -> np.ndarray:
    """A column -> float array, NaN where missing or not a number."""
    if _is_arrow(values):
        import pyarrow as pa
        import pyarrow.compute as pc

        if pa.types.is_boolean(values.type):
            values = pc.cast(values, pa.int8())
        if pa.types.is_integer(values.type) or pa.types.is_floating(values.type):
            return np.asarray(
                pc.cast(values, pa.float64(), safe=False).to_numpy(zero_copy_only=False),
                dtype=float,
            )
        values = values.to_pylist()
    try:
        return np.array(values, dtype=float)
    except (TypeError, ValueError):
        return np.array([_to_float(v) for v in values], dtype=float)


def _to_float(value) -> float:
    if isinstance(value, bool) or value is None:
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _text(values) -> np.ndarray:
    """A column -> array of str ("" where missing)."""
    if _is_arrow(values):
        values = values.to_pylist()
    return np.array(["" if v is None else str(v).strip() for v in values], dtype=str)


def _timestamps(values, unit: float) -> tuple[np.ndarray, float]:
    """A timestamp column -> ([s since the epoch], unit used) with NaN where unreadable."""
    if _is_arrow(values):
        import pyarrow as pa
        import pyarrow.compute as pc

        if pa.types.is_timestamp(values.type):
            nanoseconds = pc.cast(values, pa.timestamp("ns", tz=values.type.tz)).cast(pa.int64())
            null = np.asarray(nanoseconds.is_null().to_numpy(zero_copy_only=False), dtype=bool)
            whole = np.asarray(
                pc.fill_null(nanoseconds, 0).to_numpy(zero_copy_only=False), dtype=np.int64
            )
            seconds = (whole // 1_000_000_000).astype(float) + (whole % 1_000_000_000) * 1e-9
            seconds[null] = np.nan
            return seconds, 0.0
        if pa.types.is_string(values.type) or pa.types.is_large_string(values.type):
            return _iso_times(values.to_pylist()), 0.0
    if not _is_arrow(values) and any(isinstance(v, str) for v in values[:100]):
        return _iso_times(values), 0.0
    numbers = _numeric(values)
    if unit == 0.0:
        finite = numbers[np.isfinite(numbers)]
        first = abs(float(finite[0])) if finite.size else 0.0
        # 1e11 s is the year 5138; 1e11 ms is 1973: the magnitudes do not overlap in 1973-5138.
        unit = 1.0 if first < 1e11 else 1e-3 if first < 1e14 else 1e-6 if first < 1e17 else 1e-9
    return numbers * unit, unit


def _iso_times(values) -> np.ndarray:
    seconds = np.full(len(values), np.nan)
    for index, value in enumerate(values):
        if isinstance(value, str):
            try:
                moment = datetime.datetime.fromisoformat(value.strip())
            except ValueError:
                continue
            if moment.tzinfo is None:
                moment = moment.replace(tzinfo=datetime.UTC)
            seconds[index] = moment.timestamp()
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            seconds[index] = float(value)
    return seconds


def _column(path: Path, columns: Mapping[str, object], name: str, field_name: str) -> Any:
    if name not in columns:
        shown = ", ".join(columns)
        raise RecordingError(
            f"{path}: no column {name!r} for {field_name} (columns: {shown or 'none'})"
        )
    return columns[name]


def read_state_vectors(
    path: Path | str,
    file_format: str = "auto",
    schema: TableSchema | None = None,
    limits: RowLimits | None = None,
) -> tuple[StateVectors, ReadReport]:
    """Read a recording into SI arrays (module docstring).

    Args:
        path: the file.
        file_format: "auto" (from the file name) or one of FORMATS.
        schema: column names and units (default: the ``traffic`` preset).
        limits: impossible values (default: RowLimits()).

    Returns:
        (the usable reports sorted by aircraft then time, what reading found).

    Raises:
        RecordingError: the file cannot be read as a whole.
        ValueError: an unknown format.
    """
    path = Path(path)
    schema = schema or TableSchema()
    limits = limits or RowLimits()
    chosen = detect_format(path) if file_format == "auto" else file_format
    if chosen not in FORMATS:
        raise ValueError(f"unknown recording format {file_format!r} ({', '.join(FORMATS)})")
    data = _read_bytes(path)
    columns: Mapping[str, object]
    if chosen == "json":
        columns, malformed = _json_columns(path, data)
    elif chosen == "jsonl":
        columns, malformed = _jsonl_columns(path, data)
    elif chosen == "csv":
        columns, malformed = _csv_columns(
            path, data, (schema.icao24, schema.callsign, schema.typecode)
        )
    else:
        columns, malformed = _parquet_columns(path, data)
    report = ReadReport(path=str(path), format=chosen)

    raw = {name: _column(path, columns, getattr(schema, name), name) for name in REQUIRED}
    rows = len(raw["timestamp"])
    report.rows_read = rows + malformed
    time, report.timestamp_unit = _timestamps(raw["timestamp"], schema.timestamp_unit)
    icao24 = np.char.lower(_text(raw["icao24"]))
    latitude = _numeric(raw["latitude"])
    longitude = _numeric(raw["longitude"])
    altitude = _numeric(raw["altitude"]) * schema.altitude_unit
    groundspeed = _numeric(raw["groundspeed"]) * schema.groundspeed_unit
    track = _numeric(raw["track"]) * schema.track_unit
    vertical_rate = _numeric(raw["vertical_rate"]) * schema.vertical_rate_unit

    def optional(name: str) -> object | None:
        column = getattr(schema, name)
        return columns.get(column) if column else None

    callsign_column = optional("callsign")
    callsign = _text(callsign_column) if callsign_column is not None else np.full(rows, "")
    typecode_column = optional("typecode")
    typecode = (
        np.char.upper(_text(typecode_column)) if typecode_column is not None else np.full(rows, "")
    )
    onground_column = optional("onground")
    on_ground = (
        _numeric(onground_column) > 0.5 if onground_column is not None else np.zeros(rows, bool)
    )

    numbers = np.stack([time, latitude, longitude, altitude, groundspeed, track, vertical_rate])
    missing = ~np.all(np.isfinite(numbers), axis=0) | (icao24 == "")
    with np.errstate(invalid="ignore"):
        impossible = ~missing & (
            (np.abs(latitude) > 90.0)
            | (np.abs(longitude) > 180.0)
            | (altitude < limits.min_altitude)
            | (altitude > limits.max_altitude)
            | (groundspeed < 0.0)
            | (groundspeed > limits.max_groundspeed)
            | (np.abs(vertical_rate) > limits.max_vertical_rate)
            | (time < limits.earliest)
            | (time > limits.latest)
        )
    bad = missing | impossible
    for reason, count in (
        (MISSING, np.count_nonzero(missing)),
        (OUT_OF_RANGE, np.count_nonzero(impossible)),
        (MALFORMED, malformed),
    ):
        if count:
            report.bad_rows[reason] = int(count)
    grounded = ~bad & on_ground
    report.on_ground = int(np.count_nonzero(grounded))
    keep = np.flatnonzero(~bad & ~grounded)
    order = keep[np.lexsort((time[keep], icao24[keep]))]
    repeated = np.zeros(order.size, bool)
    if order.size > 1:
        repeated[1:] = (icao24[order][1:] == icao24[order][:-1]) & (
            time[order][1:] == time[order][:-1]
        )
    report.duplicates = int(np.count_nonzero(repeated))
    order = order[~repeated]
    report.usable = int(order.size)
    if order.size == 0:
        raise RecordingError(f"{path}: no usable state vector: {report.summary()}")
    vectors = StateVectors(
        time=time[order],
        icao24=icao24[order],
        callsign=callsign[order],
        typecode=typecode[order],
        latitude_deg=latitude[order],
        longitude_deg=longitude[order],
        altitude=altitude[order],
        east_velocity=groundspeed[order] * np.sin(track[order]),
        north_velocity=groundspeed[order] * np.cos(track[order]),
        vertical_rate=vertical_rate[order],
    )
    return vectors, report
