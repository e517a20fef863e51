"""Policy tables: one self-verifying file per table.

File layout (all integers little-endian)::

    offset  size  content
    0       8     magic b"ATMREACH"
    8       4     format version (uint32), currently 1
    12      8     payload length in bytes (uint64)
    20      32    SHA-256 of the payload
    52      ...   payload: an uncompressed .npz archive (numpy, allow_pickle=False)

The payload holds the arrays ``values`` (float32, (n_steps + 1, *grid.shape), by steps
to go), ``control_policy`` and ``adversary_policy`` (int8, see :mod:`atm_reach.dp`),
``control_actions`` and ``adversary_actions`` (float64, (n, action_dim) in SI units),
and ``metadata`` (the UTF-8 bytes of a JSON document: problem name, every problem
parameter, the grid, the objective, the out-of-domain convention, kernel diagnostics,
the library version, and ``content_hash``). The payload is a plain .npz: strip the first
52 bytes and ``numpy.load`` reads it.

Two digests, two purposes: the file checksum covers every payload byte (a flipped or
missing byte anywhere is refused); the content hash is the identity of the table --
SHA-256 over the canonical JSON of the metadata (without the hash) and every array's
name, dtype, shape and bytes -- so the node can say which table (and which forecast) it
serves, independent of how the file was written.

:func:`load_table` checks magic, version, length, checksum, archive structure, every
array's presence, dtype and shape against the grid, value range, policy index range,
the content hash, the library's major version, and optionally the expected problem and
parameters. Anything wrong raises a subclass of :class:`TableError`; nothing else
escapes it.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import struct
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .grid import Grid

MAGIC = b"ATMREACH"
FORMAT_VERSION = 1
_HEADER = struct.Struct("<8sIQ32s")
_ARRAYS = ("values", "control_policy", "adversary_policy", "control_actions", "adversary_actions")


class TableError(Exception):
    """A table file cannot be used (base class of every error of this module)."""


class TableCorruptedError(TableError):
    """The file is damaged, truncated, not a table, or internally inconsistent."""


class TableMismatchError(TableError):
    """The file is a valid table but not the one asked for (problem, parameters, version)."""


def library_version() -> str:
    from . import __version__

    return __version__


@dataclass(frozen=True)
class ReachTable:
    """A solved reach-avoid game, ready to be queried or written.

    Attributes:
        problem: registry name, e.g. ``"conflict"``.
        grid: the state grid (SI units).
        values: float32, (n_steps + 1, *grid.shape): ``values[s]`` with ``s`` steps to go
            (for a stationary table, n_steps = 1 and ``values[1]`` is the fixed point).
        control_policy: int8 control indices, (n_steps, *grid.shape) or
            (n_steps, n_adversary, *grid.shape) for an adversary-first game; -1: no decision.
        adversary_policy: int8, (n_steps, n_control, *grid.shape) or (n_steps, *grid.shape);
            shape (0,) for a single-player problem (one adversary action: nothing to store).
        control_actions: float64, (n_control, control_dim) [SI], index -> action.
        adversary_actions: float64, (n_adversary, adversary_dim) [SI].
        parameters: every parameter of the problem (JSON-compatible).
        metadata: everything else worth keeping (objective, conventions, diagnostics, ...).
    """

    problem: str
    grid: Grid
    values: np.ndarray
    control_policy: np.ndarray
    adversary_policy: np.ndarray
    control_actions: np.ndarray
    adversary_actions: np.ndarray
    parameters: dict[str, Any]
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return int(self.values.shape[0] - 1)

    @property
    def stationary(self) -> bool:
        return bool(self.metadata.get("stationary", False))

    def document(self) -> dict[str, Any]:
        """The JSON document stored with the arrays (without ``content_hash``)."""
        document = {
            "format_version": FORMAT_VERSION,
            "problem": self.problem,
            "library": "atm_reach",
            "library_version": self.metadata.get("library_version", library_version()),
            "grid": self.grid.to_dict(),
            "parameters": self.parameters,
            "metadata": {
                k: v
                for k, v in self.metadata.items()
                if k not in ("library_version", "content_hash")
            },
        }
        return _jsonable(document)

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "values": np.ascontiguousarray(self.values, dtype=np.float32),
            "control_policy": np.ascontiguousarray(self.control_policy, dtype=np.int8),
            "adversary_policy": np.ascontiguousarray(self.adversary_policy, dtype=np.int8),
            "control_actions": np.ascontiguousarray(
                np.atleast_2d(self.control_actions), dtype=np.float64
            ),
            "adversary_actions": np.ascontiguousarray(
                np.atleast_2d(self.adversary_actions), dtype=np.float64
            ),
        }

    @property
    def content_hash(self) -> str:
        """SHA-256 (hex) of the metadata document and every array (module docstring)."""
        return content_hash(self.document(), self.arrays())


def _jsonable(value: Any) -> Any:
    """Plain JSON types only (numpy scalars and arrays converted, tuples to lists)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError("table metadata must be finite numbers")
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"cannot store {type(value).__name__} in table metadata")


def _canonical(document: dict[str, Any]) -> bytes:
    return json.dumps(document, sort_keys=True, separators=(",", ":"), allow_nan=False).encode(
        "utf-8"
    )


def content_hash(document: dict[str, Any], arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 over the canonical JSON of ``document`` and the arrays (name, dtype, shape,
    bytes)."""
    digest = hashlib.sha256()
    digest.update(_canonical({k: v for k, v in document.items() if k != "content_hash"}))
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(name.encode())
        digest.update(array.dtype.str.encode())
        digest.update(repr(tuple(array.shape)).encode())
        digest.update(array.data.cast("B"))
    return digest.hexdigest()


def save_table(table: ReachTable, path: str | os.PathLike) -> str:
    """Write ``table`` to ``path`` atomically (temporary file + rename).

    Returns:
        The table's content hash.
    """
    arrays = table.arrays()
    document = table.document()
    document["content_hash"] = content_hash(document, arrays)
    buffer = io.BytesIO()
    metadata = np.frombuffer(_canonical(document), dtype=np.uint8)
    np.savez(buffer, metadata=metadata, allow_pickle=True, **arrays)
    payload = buffer.getvalue()
    header = _HEADER.pack(MAGIC, FORMAT_VERSION, len(payload), hashlib.sha256(payload).digest())
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(header)
            stream.write(payload)
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise
    return document["content_hash"]


def load_table(
    path: str | os.PathLike,
    expected_problem: str | None = None,
    expected_parameters: dict[str, Any] | None = None,
) -> ReachTable:
    """Read and verify a table file (module docstring lists the checks).

    Args:
        path: the file.
        expected_problem: refuse a table of another problem.
        expected_parameters: refuse a table whose parameters differ in any of these keys.

    Raises:
        TableCorruptedError: damaged, truncated, foreign or inconsistent file.
        TableMismatchError: a valid table of another problem, parameters or major version.
    """
    try:
        raw = Path(path).read_bytes()
    except OSError as error:
        raise TableCorruptedError(f"cannot read table file {path}: {error}") from error
    try:
        return _parse(raw, str(path), expected_problem, expected_parameters)
    except TableError:
        raise
    except Exception as error:  # noqa: BLE001 -- anything a damaged file provokes
        raise TableCorruptedError(
            f"table file {path} is damaged: {type(error).__name__}: {error}"
        ) from error


def _parse(
    raw: bytes, name: str, expected_problem: str | None, expected_parameters: dict[str, Any] | None
) -> ReachTable:
    if len(raw) < _HEADER.size:
        raise TableCorruptedError(f"{name}: {len(raw)} bytes is too short for a table header")
    magic, version, length, checksum = _HEADER.unpack_from(raw)
    if magic != MAGIC:
        raise TableCorruptedError(f"{name}: not an atm_reach table (bad magic {magic!r})")
    if version != FORMAT_VERSION:
        raise TableMismatchError(
            f"{name}: table format version {version}, this library reads {FORMAT_VERSION}"
        )
    payload = raw[_HEADER.size :]
    if len(payload) != length:
        raise TableCorruptedError(
            f"{name}: truncated or padded: payload has {len(payload)} bytes, header says {length}"
        )
    if hashlib.sha256(payload).digest() != checksum:
        raise TableCorruptedError(f"{name}: checksum mismatch (the file was modified or damaged)")
    try:
        archive = np.load(io.BytesIO(payload), allow_pickle=False)
        with archive:
            contents = {key: archive[key] for key in archive.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as error:
        raise TableCorruptedError(f"{name}: payload is not a readable archive: {error}") from error
    missing = [key for key in _ARRAYS + ("metadata",) if key not in contents]
    if missing:
        raise TableCorruptedError(f"{name}: missing arrays {missing}")
    metadata_bytes = contents.pop("metadata")
    if metadata_bytes.dtype != np.uint8 or metadata_bytes.ndim != 1:
        raise TableCorruptedError(f"{name}: metadata is not a byte string")
    try:
        document = json.loads(metadata_bytes.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise TableCorruptedError(f"{name}: metadata is not valid JSON: {error}") from error
    if not isinstance(document, dict):
        raise TableCorruptedError(f"{name}: metadata is not a JSON object")
    for key in (
        "problem",
        "grid",
        "parameters",
        "metadata",
        "library_version",
        "content_hash",
        "format_version",
    ):
        if key not in document:
            raise TableCorruptedError(f"{name}: metadata lacks {key!r}")
    arrays = {key: contents[key] for key in _ARRAYS}
    if content_hash(document, arrays) != document["content_hash"]:
        raise TableCorruptedError(f"{name}: content hash mismatch (arrays or metadata altered)")
    grid = Grid.from_dict(document["grid"])
    table = ReachTable(
        problem=str(document["problem"]),
        grid=grid,
        values=arrays["values"],
        control_policy=arrays["control_policy"],
        adversary_policy=arrays["adversary_policy"],
        control_actions=arrays["control_actions"],
        adversary_actions=arrays["adversary_actions"],
        parameters=document["parameters"],
        metadata=dict(
            document["metadata"],
            library_version=document["library_version"],
            content_hash=document["content_hash"],
        ),
    )
    _check_consistency(table, name)
    _check_version(str(document["library_version"]), name)
    if expected_problem is not None and table.problem != expected_problem:
        raise TableMismatchError(
            f"{name}: table is for problem {table.problem!r}, expected {expected_problem!r}"
        )
    if expected_parameters is not None:
        expected = _jsonable(expected_parameters)
        differing = sorted(
            key for key in expected if table.parameters.get(key, _MISSING) != expected[key]
        )
        if differing:
            details = ", ".join(
                f"{key}: file {table.parameters.get(key, '<missing>')!r} != {expected[key]!r}"
                for key in differing
            )
            raise TableMismatchError(
                f"{name}: parameters differ from the expected ones ({details})"
            )
    return table


_MISSING = object()


def _check_version(version: str, name: str) -> None:
    ours = library_version().split(".")[0]
    if version.split(".")[0] != ours:
        raise TableMismatchError(
            f"{name}: written by atm_reach {version}, this is {library_version()}"
        )


def _check_consistency(table: ReachTable, name: str) -> None:
    """Shapes, dtypes and ranges of a table's arrays against its grid and action sets."""
    shape = table.grid.shape
    values = table.values
    if (
        values.dtype != np.float32
        or values.ndim != len(shape) + 1
        or values.shape[1:] != shape
        or values.shape[0] < 1
    ):
        raise TableCorruptedError(
            f"{name}: values have shape {values.shape} {values.dtype}, grid is {shape}"
        )
    if (
        not np.all(np.isfinite(values))
        or values.min(initial=0.0) < -1e-6
        or values.max(initial=0.0) > 1 + 1e-6
    ):
        raise TableCorruptedError(f"{name}: values outside [0, 1] or not finite")
    n_steps = values.shape[0] - 1
    n_control, n_adversary = len(table.control_actions), len(table.adversary_actions)
    if (
        table.control_actions.ndim != 2
        or table.adversary_actions.ndim != 2
        or n_control < 1
        or n_adversary < 1
    ):
        raise TableCorruptedError(f"{name}: action tables must be 2-D and non-empty")
    for label, policy, count, other in (
        ("control", table.control_policy, n_control, n_adversary),
        ("adversary", table.adversary_policy, n_adversary, n_control),
    ):
        if policy.dtype != np.int8:
            raise TableCorruptedError(f"{name}: {label} policy is {policy.dtype}, expected int8")
        if policy.shape == (0,) and (label == "control" or n_adversary == 1):
            # nothing stored: a single-player adversary, or actions evaluated at query time
            continue
        if policy.shape not in ((n_steps,) + shape, (n_steps, other) + shape):
            raise TableCorruptedError(
                f"{name}: {label} policy has shape {policy.shape}, expected "
                f"{(n_steps,) + shape} or {(n_steps, other) + shape}"
            )
        if policy.size and (policy.min() < -1 or policy.max() >= count):
            raise TableCorruptedError(f"{name}: {label} policy indices outside [-1, {count})")
