"""``atm_msgs/AircraftStateArray`` in its serialized form, without a message object per aircraft.

rclpy converts a message to its C form field by field in Python: for a few hundred aircraft
that costs far more than flying them, and decoding one costs as much again. This module
writes and reads the message's serialized form (OMG CDR, the XCDR1 encoding that ROS 2's
DDS middlewares use on the wire: a 4-byte encapsulation header, then the fields in
declaration order, each aligned to its own size counted from the end of that header;
strings as a uint32 length that counts the terminating NUL, the UTF-8 bytes and the NUL;
sequences as a uint32 count and their elements) with NumPy.

Writing (:class:`RecordTable`, :func:`encode_states`): an aircraft's record is a
*template*, its bytes with the strings (callsign, type, edge names, route, runway) and the
fields that change with them, plus where its numbers go. The caller keeps one template per
aircraft and makes a new one only when a string changes; each message is then the
templates joined, with the numbers that change every step (position, airspeed, ground
velocity, heading, turn rate, flight-path angle, mass: eleven float64 in a row, and the
flight mode) written into them column by column. Every record ends with a float64
(``entry_time``), so every record but the first starts 8-aligned; the first is laid out
afresh for the phase the header leaves it.

Reading (:func:`decode_states`): one pass over the records in Python finds where each
record's fields lie (strings have variable lengths), and the numbers are then read as
NumPy columns. :class:`StateColumns` holds the result.

Both directions are checked against rclpy's own (de)serialization in the tests, and the
simulator checks the encoder against it at start-up (:func:`rclpy_disagrees`), falling
back to message objects if a middleware ever reads the bytes differently.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

#: CDR encapsulation of a little-endian XCDR1 payload (representation id 0x0001, options 0).
ENCAPSULATION_LE = b"\x00\x01\x00\x00"
#: The float64 fields written every message, in message order (a contiguous run in each record).
DOUBLE_FIELDS = (
    "position.x",
    "position.y",
    "position.z",
    "true_airspeed",
    "ground_velocity.x",
    "ground_velocity.y",
    "ground_velocity.z",
    "heading",
    "turn_rate",
    "flight_path_angle",
    "mass",
)
N_DOUBLES = len(DOUBLE_FIELDS)

_U32_LE = struct.Struct("<I")
_F64_LE = struct.Struct("<d")


class CodecError(ValueError):
    """Serialized bytes that are not a well-formed AircraftStateArray."""


class Record(NamedTuple):
    """One aircraft's serialized record with its numbers left to write.

    Attributes:
        data: the record's bytes (the numbers written into it as given when it was made).
        doubles_at: byte offset in ``data`` of its eleven float64 (DOUBLE_FIELDS).
        mode_at: byte offset in ``data`` of its flight mode (uint8).
        phase: offset modulo 8, from the CDR origin, that the record was laid out for (0 or 4).
    """

    data: bytes
    doubles_at: int
    mode_at: int
    phase: int


def _string(out: bytearray, phase: int, text: str) -> None:
    """Append a CDR string (4-aligned length counting the NUL, UTF-8 bytes, NUL)."""
    _align(out, phase, 4)
    encoded = text.encode("utf-8")
    out += _U32_LE.pack(len(encoded) + 1)
    out += encoded
    out.append(0)


def _align(out: bytearray, phase: int, size: int) -> None:
    pad = -(phase + len(out)) % size
    if pad:
        out += bytes(pad)


def make_record(
    callsign: str,
    wake_category: int,
    icao_type: str,
    doubles: Sequence[float] | np.ndarray,
    flight_mode: int,
    edge_from: str = "",
    edge_to: str = "",
    edge_progress: float = 0.0,
    route: Sequence[str] = (),
    holds_remaining: int = 0,
    runway: str = "",
    entry_time: float = 0.0,
    phase: int = 0,
) -> Record:
    """An aircraft's AircraftState record, laid out to start at ``phase`` (mod 8) from the CDR
    origin.

    Args:
        doubles: the eleven DOUBLE_FIELDS values (written into the record; a message overwrites
            them).
        wake_category, flight_mode, holds_remaining: uint8 values (0..255).
    """
    out = bytearray()
    _string(out, phase, callsign)
    out.append(int(wake_category) & 0xFF)
    _string(out, phase, icao_type)
    _align(out, phase, 8)
    doubles_at = len(out)
    out += np.asarray(doubles, dtype="<f8").reshape(N_DOUBLES).tobytes()
    mode_at = len(out)
    out.append(int(flight_mode) & 0xFF)
    _string(out, phase, edge_from)
    _string(out, phase, edge_to)
    _align(out, phase, 8)
    out += _F64_LE.pack(float(edge_progress))
    _align(out, phase, 4)
    out += _U32_LE.pack(len(route))
    for name in route:
        _string(out, phase, name)
    out.append(int(holds_remaining) & 0xFF)
    _string(out, phase, runway)
    _align(out, phase, 8)
    out += _F64_LE.pack(float(entry_time))
    return Record(bytes(out), doubles_at, mode_at, phase)


def _header(seconds: float, frame_id: str, count: int) -> bytes:
    """Header (stamp, frame_id) and the aircraft count, from the CDR origin."""
    whole = math.floor(seconds)
    nanoseconds = int(round((seconds - whole) * 1e9))
    if nanoseconds >= 1_000_000_000:
        whole, nanoseconds = whole + 1, nanoseconds - 1_000_000_000
    out = bytearray(struct.pack("<iI", int(whole), nanoseconds))
    _string(out, 0, frame_id)
    _align(out, 0, 4)
    out += _U32_LE.pack(count)
    return bytes(out)


class RecordTable:
    """Templates of a fleet with their lengths and offsets as arrays, for repeated encoding.

    The table keeps the lengths and offsets as it is edited, so that a message costs no
    per-aircraft Python work but joining the templates' bytes.
    """

    def __init__(self) -> None:
        self.records: list[Record] = []
        self._data: list[bytes] = []  # the records' bytes, to join
        self.lengths = np.zeros(0, dtype=np.int64)
        self.doubles_at = np.zeros(0, dtype=np.int64)
        self.modes_at = np.zeros(0, dtype=np.int64)
        self._version = 0  # changes with every edit
        # (version, header length, first record) -> the records' bytes joined and where the
        # numbers go in the message, when there are no extra records
        self._joined: tuple[tuple[int, int, bytes], np.ndarray, np.ndarray, np.ndarray] | None = (
            None
        )

    def __len__(self) -> int:
        return len(self.records)

    def reset(self, records: Sequence[Record]) -> None:
        """Replace every template (phase 0 each)."""
        if any(record.phase != 0 for record in records):
            raise ValueError("table records must be laid out at phase 0")
        self.records = list(records)
        self._version += 1
        self._data = [record.data for record in self.records]
        n = len(self.records)
        self.lengths = np.fromiter((len(r.data) for r in self.records), dtype=np.int64, count=n)
        self.doubles_at = np.fromiter((r.doubles_at for r in self.records), np.int64, count=n)
        self.modes_at = np.fromiter((r.mode_at for r in self.records), np.int64, count=n)

    def set(self, index: int, record: Record) -> None:
        """Replace the template of aircraft ``index`` (phase 0)."""
        if record.phase != 0:
            raise ValueError("table records must be laid out at phase 0")
        self.records[index] = record
        self._version += 1
        self._data[index] = record.data
        self.lengths[index] = len(record.data)
        self.doubles_at[index] = record.doubles_at
        self.modes_at[index] = record.mode_at

    def encode(
        self,
        seconds: float,
        frame_id: str,
        doubles: np.ndarray,
        modes: np.ndarray,
        first_record: Callable[[int], Record] | None = None,
        extra: Sequence[Record] = (),
        extra_doubles: np.ndarray | None = None,
        extra_modes: np.ndarray | None = None,
    ) -> bytes:
        """The serialized message of the table's aircraft, then ``extra`` ones (phase 0 each).

        Args:
            doubles, modes: (n, 11) and (n,) for the table's aircraft.
            first_record: callable phase -> the message's first record laid out at that phase
                (the table's first aircraft, or the first extra one when the table is empty);
                None: the first record re-laid out (:func:`relayout`).
            extra, extra_doubles, extra_modes: more aircraft after the table's (arrivals).
        """
        n, m = len(self.records), len(extra)
        total = n + m
        head = _header(seconds, frame_id, total)
        phase = len(head) % 8
        doubles = np.asarray(doubles, dtype=float).reshape(n, N_DOUBLES)
        modes = np.asarray(modes).reshape(n)
        lengths, doubles_at, modes_at = self.lengths, self.doubles_at, self.modes_at
        first = self.records[0] if n else (extra[0] if m else None)
        data = self._data
        if m:
            if any(record.phase != 0 for record in extra):
                raise ValueError("extra records must be laid out at phase 0")
            data = data + [record.data for record in extra]
            lengths = np.concatenate(
                [lengths, np.fromiter((len(r.data) for r in extra), np.int64, count=m)]
            )
            doubles_at = np.concatenate(
                [doubles_at, np.fromiter((r.doubles_at for r in extra), np.int64, count=m)]
            )
            modes_at = np.concatenate(
                [modes_at, np.fromiter((r.mode_at for r in extra), np.int64, count=m)]
            )
            doubles = np.concatenate(
                [doubles, np.asarray(extra_doubles, dtype=float).reshape(m, N_DOUBLES)]
            )
            modes = np.concatenate([modes, np.asarray(extra_modes).reshape(m)])
        prefix = ENCAPSULATION_LE + head
        if first is None:
            return prefix
        if first.phase != phase:
            first = first_record(phase) if first_record is not None else relayout(first, phase)
            if first.phase != phase:
                raise ValueError(f"the first record must be laid out at phase {phase}")
            lengths, doubles_at, modes_at = lengths.copy(), doubles_at.copy(), modes_at.copy()
            lengths[0], doubles_at[0], modes_at[0] = (
                len(first.data),
                first.doubles_at,
                first.mode_at,
            )
        # The records' bytes and where the numbers go in them stay the same from message to
        # message until the table or the first record changes: kept (without extra records).
        key = (self._version, len(head), first.data)
        if m == 0 and self._joined is not None and self._joined[0] == key:
            _, records, doubles_index, modes_index = self._joined
        else:
            records = np.frombuffer(first.data + b"".join(data[1:]), dtype=np.uint8)
            starts = len(head) + np.concatenate(([0], np.cumsum(lengths[:-1])))
            doubles_index = ((starts + doubles_at) // 8)[:, None] + np.arange(N_DOUBLES)
            modes_index = starts + modes_at
            if m == 0:
                self._joined = (key, records, doubles_index, modes_index)
        # One buffer: the encapsulation, the header, then the records, numbers written in. It
        # starts where the CDR origin (after the encapsulation) is 8-aligned in memory: the
        # float64 view is then aligned, and writing into it several times faster.
        size = len(prefix) + len(records)
        storage = np.empty(size + 8, dtype=np.uint8)
        start = -(storage.ctypes.data + len(ENCAPSULATION_LE)) % 8
        message = storage[start : start + size]
        message[: len(prefix)] = np.frombuffer(prefix, dtype=np.uint8)
        message[len(prefix) :] = records
        body = message[len(ENCAPSULATION_LE) :]
        words = body[: len(body) // 8 * 8].view("<f8")
        words[doubles_index] = doubles
        body[modes_index] = modes.astype(np.uint8)
        return message.tobytes()


# --------------------------------------------------------------------------- decoding
@dataclass
class StateColumns:
    """The aircraft of one AircraftStateArray as columns (SI, ENU), in message order.

    Attributes:
        stamp_sec, stamp_nanosec: header stamp (``stamp``: in seconds); frame_id: header frame.
        callsign, icao_type, edge_from, edge_to, runway: n strings each.
        route: n tuples of names (the remaining route, the next one first).
        doubles: (n, 11) DOUBLE_FIELDS values; the properties below are views of its columns.
        wake_category, flight_mode, holds_remaining: (n,) integers.
        edge_progress [m], entry_time [s]: (n,).
    """

    stamp_sec: int
    stamp_nanosec: int
    frame_id: str
    callsign: list[str]
    wake_category: np.ndarray
    icao_type: list[str]
    doubles: np.ndarray
    flight_mode: np.ndarray
    edge_from: list[str]
    edge_to: list[str]
    edge_progress: np.ndarray
    route: list[tuple[str, ...]]
    holds_remaining: np.ndarray
    runway: list[str]
    entry_time: np.ndarray

    def __len__(self) -> int:
        return len(self.callsign)

    @property
    def stamp(self) -> float:
        """Header stamp [s]."""
        return self.stamp_sec + self.stamp_nanosec * 1e-9

    @property
    def position(self) -> np.ndarray:
        """(n, 3) ENU [m]."""
        return self.doubles[:, 0:3]

    @property
    def true_airspeed(self) -> np.ndarray:
        return self.doubles[:, 3]

    @property
    def ground_velocity(self) -> np.ndarray:
        """(n, 3) [m/s]."""
        return self.doubles[:, 4:7]

    @property
    def heading(self) -> np.ndarray:
        return self.doubles[:, 7]

    @property
    def turn_rate(self) -> np.ndarray:
        return self.doubles[:, 8]

    @property
    def flight_path_angle(self) -> np.ndarray:
        return self.doubles[:, 9]

    @property
    def mass(self) -> np.ndarray:
        return self.doubles[:, 10]


def peek_count(raw: bytes) -> int:
    """The aircraft count of a serialized AircraftStateArray, read without decoding; -1 if the
    bytes are not plain CDR (then decode them to know)."""
    if len(raw) < 16 or raw[0] != 0 or raw[1] not in (0, 1):
        return -1
    unpack = struct.Struct("<I" if raw[1] == 1 else ">I").unpack_from
    at = 4 + ((12 + unpack(raw, 12)[0] + 3) & ~3)
    if at + 4 > len(raw):
        return -1
    return int(unpack(raw, at)[0])


def decode_states(raw: bytes, labels: bool = True) -> StateColumns:
    """Serialized AircraftStateArray (plain CDR, either byte order) -> StateColumns.

    Args:
        raw: the serialized message, encapsulation header first.
        labels: also decode ``icao_type``, ``edge_from``, ``edge_to`` and ``runway`` (else
            they are empty strings; callsigns and routes are always decoded).

    Raises:
        CodecError: not plain CDR, truncated, or a length that runs past the end.
    """
    if len(raw) < 16 or raw[0] != 0 or raw[1] not in (0, 1):
        raise CodecError("not a plain CDR payload")
    raw = bytes(raw)
    little = raw[1] == 1
    unpack = struct.Struct("<I" if little else ">I").unpack_from
    end_of_data = len(raw)
    # Offsets below count from the CDR origin (raw[4]); ``at + 4`` indexes raw.
    try:
        seconds, nanoseconds = struct.unpack_from("<iI" if little else ">iI", raw, 4)
        (length,) = unpack(raw, 12)
        if length < 1 or 16 + length > end_of_data:
            raise CodecError("frame_id runs past the end")
        frame_id = raw[16 : 15 + length].decode("utf-8")
        at = (12 + length + 3) & ~3
        (count,) = unpack(raw, at + 4)
        at += 4
    except struct.error as error:
        raise CodecError(f"truncated header: {error}") from None
    if count > (end_of_data - at) // 100:  # every record takes more than 100 bytes
        raise CodecError(f"{count} aircraft cannot fit in {end_of_data} bytes")
    callsigns: list[str] = []
    icao_types: list[str] = []
    edges_from: list[str] = []
    edges_to: list[str] = []
    routes: list[tuple[str, ...]] = []
    runways: list[str] = []
    # byte offsets from the CDR origin per aircraft: wake, doubles, mode, edge progress,
    # holds, entry time
    offsets = np.zeros((count, 6), dtype=np.int64)
    rows = offsets.tolist() if count else []
    empty = ""
    try:
        for index in range(count):
            # callsign (string at a 4-aligned offset: records start 4-aligned, see module doc)
            at = (at + 3) & ~3
            (length,) = unpack(raw, at + 4)
            callsign = raw[at + 8 : at + 7 + length].decode("utf-8")
            at += 4 + length
            wake = at
            at = (at + 4) & ~3  # the wake byte, then the next 4-aligned offset
            (length,) = unpack(raw, at + 4)
            icao_type = raw[at + 8 : at + 7 + length].decode("utf-8") if labels else empty
            at = (at + 4 + length + 7) & ~7
            doubles = at
            mode = at + 8 * N_DOUBLES
            at = (mode + 4) & ~3
            (length,) = unpack(raw, at + 4)
            edge_from = raw[at + 8 : at + 7 + length].decode("utf-8") if labels else empty
            at = (at + 4 + length + 3) & ~3
            (length,) = unpack(raw, at + 4)
            edge_to = raw[at + 8 : at + 7 + length].decode("utf-8") if labels else empty
            at = (at + 4 + length + 7) & ~7
            progress = at
            at += 8  # 8-aligned, so the route count that follows is 4-aligned
            (names,) = unpack(raw, at + 4)
            at += 4
            if names > (end_of_data - at) // 5:
                raise CodecError("route length runs past the end")
            route = []
            for _ in range(names):
                at = (at + 3) & ~3
                (length,) = unpack(raw, at + 4)
                route.append(raw[at + 8 : at + 7 + length].decode("utf-8"))
                at += 4 + length
            holds = at
            at = (at + 4) & ~3
            (length,) = unpack(raw, at + 4)
            runway = raw[at + 8 : at + 7 + length].decode("utf-8") if labels else empty
            at = (at + 4 + length + 7) & ~7
            rows[index] = (wake, doubles, mode, progress, holds, at)
            at += 8
            callsigns.append(callsign)
            icao_types.append(icao_type)
            edges_from.append(edge_from)
            edges_to.append(edge_to)
            routes.append(tuple(route))
            runways.append(runway)
            if at + 4 > end_of_data:
                raise CodecError("a record runs past the end")
    except (struct.error, UnicodeDecodeError) as error:
        raise CodecError(f"malformed record: {error}") from None
    if count:
        offsets = np.array(rows, dtype=np.int64)
    data = np.frombuffer(raw, dtype=np.uint8, offset=4)
    words = np.frombuffer(
        raw, dtype="<f8" if little else ">f8", offset=4, count=(end_of_data - 4) // 8
    )
    doubles_block = words[(offsets[:, 1] // 8)[:, None] + np.arange(N_DOUBLES)].astype(float)
    return StateColumns(
        stamp_sec=int(seconds),
        stamp_nanosec=int(nanoseconds),
        frame_id=frame_id,
        callsign=callsigns,
        wake_category=data[offsets[:, 0]].astype(int),
        icao_type=icao_types,
        doubles=doubles_block.reshape(count, N_DOUBLES),
        flight_mode=data[offsets[:, 2]].astype(int),
        edge_from=edges_from,
        edge_to=edges_to,
        edge_progress=words[offsets[:, 3] // 8].astype(float),
        route=routes,
        holds_remaining=data[offsets[:, 4]].astype(int),
        runway=runways,
        entry_time=words[offsets[:, 5] // 8].astype(float),
    )


def encode_states(
    seconds: float,
    frame_id: str,
    records: Sequence[Record],
    doubles: np.ndarray,
    modes: np.ndarray,
) -> bytes:
    """The serialized message of ``records`` (laid out at any phase: each is re-laid out where
    needed) with ``doubles`` (n, 11) and ``modes`` (n,) written into them."""
    table = RecordTable()
    table.reset([relayout(record, 0) for record in records])
    return table.encode(seconds, frame_id, doubles, modes)


def relayout(record: Record, phase: int) -> Record:
    """The same record laid out to start at another phase (0 or 4) from the CDR origin."""
    if record.phase == phase:
        return record
    columns = _decode_record(record)
    return make_record(
        columns.callsign[0],
        int(columns.wake_category[0]),
        columns.icao_type[0],
        columns.doubles[0],
        int(columns.flight_mode[0]),
        columns.edge_from[0],
        columns.edge_to[0],
        float(columns.edge_progress[0]),
        columns.route[0],
        int(columns.holds_remaining[0]),
        columns.runway[0],
        float(columns.entry_time[0]),
        phase=phase,
    )


def _decode_record(record: Record) -> StateColumns:
    """Decode one record, wrapped in a one-aircraft message whose first record has its phase."""
    for frame in ("", "abcd"):
        head = _header(0.0, frame, 1)
        if len(head) % 8 == record.phase:
            return decode_states(ENCAPSULATION_LE + head + record.data)
    raise ValueError(f"no header puts a record at phase {record.phase}")


def rclpy_disagrees(serialized: bytes, expected) -> str | None:
    """Why rclpy reads ``serialized`` as another message than ``expected`` (an
    AircraftStateArray), or None when it reads the same fields. Padding bytes are not
    compared: their content is unspecified (rclpy leaves whatever its buffer held).
    Needs rclpy and atm_msgs: a start-up check of the encoder."""
    from rclpy.serialization import deserialize_message

    try:
        message = deserialize_message(serialized, type(expected))
    except Exception as error:  # noqa: BLE001 - rclpy raises its own types from C
        return f"rclpy cannot read the encoded message: {error}"
    if message.header != expected.header:
        return "rclpy reads another header"
    if len(message.aircraft) != len(expected.aircraft):
        return f"rclpy reads {len(message.aircraft)} aircraft, not {len(expected.aircraft)}"
    for index, (got, wanted) in enumerate(zip(message.aircraft, expected.aircraft)):
        if got != wanted:
            return f"rclpy reads aircraft {index} ({wanted.callsign!r}) otherwise"
    return None
