"""Table files (round trip, refusal of damaged or mismatched files) and the vectorised query API.

Every damaged file must raise a :class:`TableError` subclass -- never another exception,
never load: a flipped byte anywhere, a truncated file, an altered content hash, forged
parameters or arrays (re-checksummed so that only the deeper checks can catch them), a
foreign file, another library major version, and a valid table of another problem or
with other parameters than the caller expects.
"""

from __future__ import annotations

import hashlib
import io
import json
import struct
from dataclasses import replace

import numpy as np
import pytest

from atm_reach.models.conflict import ConflictParameters
from atm_reach.problems import PROBLEMS
from atm_reach.query import PolicyLookup
from atm_reach.tables import (
    TableCorruptedError,
    TableError,
    TableMismatchError,
    content_hash,
    load_table,
    save_table,
)

pytestmark = pytest.mark.unit

HEADER = struct.Struct("<8sIQ32s")


@pytest.fixture(scope="module")
def table():
    parameters = replace(ConflictParameters.thesis(), shape=(24, 18, 16), horizon_steps=3)
    return PROBLEMS["conflict"].build(parameters, None)


@pytest.fixture()
def saved(table, tmp_path):
    path = tmp_path / "conflict.atmr"
    save_table(table, path)
    return path


def split(raw: bytes):
    magic, version, length, checksum = HEADER.unpack_from(raw)
    payload = raw[HEADER.size :]
    archive = np.load(io.BytesIO(payload), allow_pickle=False)
    contents = {k: archive[k] for k in archive.files}
    return version, contents


def forge(path, contents, version=1):
    """Write contents as a table file with a *valid* file checksum."""
    buffer = io.BytesIO()
    np.savez(buffer, **contents)
    payload = buffer.getvalue()
    path.write_bytes(
        HEADER.pack(b"ATMREACH", version, len(payload), hashlib.sha256(payload).digest()) + payload
    )


def metadata_of(contents):
    return json.loads(contents["metadata"].tobytes().decode())


def with_metadata(contents, document, rehash=True):
    contents = dict(contents)
    if rehash:
        arrays = {k: v for k, v in contents.items() if k != "metadata"}
        document = dict(document, content_hash=content_hash(document, arrays))
    contents["metadata"] = np.frombuffer(json.dumps(document).encode(), dtype=np.uint8)
    return contents


def test_round_trip(table, saved):
    loaded = load_table(saved, expected_problem="conflict", expected_parameters=table.parameters)
    for name, array in table.arrays().items():
        np.testing.assert_array_equal(getattr(loaded, name), array)
        assert getattr(loaded, name).dtype == array.dtype
    assert loaded.grid == table.grid
    assert loaded.parameters == json.loads(json.dumps(table.parameters))
    assert loaded.metadata["content_hash"] == table.content_hash == loaded.content_hash
    assert loaded.metadata["library_version"] == "0.1.0"
    assert loaded.metadata["kernel"]["max_tail_mass_per_step"] >= 0.0
    states = np.array([[6000.0, 2000.0, 2.0], [-3000.0, -4000.0, 0.3]])
    a, b = PolicyLookup(table).query(states, 3), PolicyLookup(loaded).query(states, 3)
    np.testing.assert_array_equal(a.probability, b.probability)
    np.testing.assert_array_equal(a.maneuver, b.maneuver)


def test_every_flipped_byte_is_refused(saved):
    raw = saved.read_bytes()
    rng = np.random.default_rng(3)
    positions = sorted(
        set(range(0, 64)) | set(rng.integers(64, len(raw), 150).tolist()) | {len(raw) - 1}
    )
    for position in positions:
        damaged = bytearray(raw)
        damaged[position] ^= 0x5A
        saved.write_bytes(bytes(damaged))
        with pytest.raises(TableError):
            load_table(saved)


def test_truncated_and_empty_files_are_refused(saved):
    raw = saved.read_bytes()
    for length in (0, 5, 51, 52, 200, len(raw) // 2, len(raw) - 1):
        saved.write_bytes(raw[:length])
        with pytest.raises(TableCorruptedError):
            load_table(saved)
    saved.write_bytes(raw + b"\0")
    with pytest.raises(TableCorruptedError, match="truncated or padded"):
        load_table(saved)


def test_wrong_content_hash_is_refused(saved):
    version, contents = split(saved.read_bytes())
    document = metadata_of(contents)
    document["content_hash"] = "0" * 64
    forge(saved, with_metadata(contents, document, rehash=False))
    with pytest.raises(TableCorruptedError, match="content hash"):
        load_table(saved)


def test_altered_values_or_parameters_are_refused(saved):
    raw = saved.read_bytes()
    _, contents = split(raw)
    values = contents["values"].copy()
    values[-1, 3, 4, 5] = 0.5 if values[-1, 3, 4, 5] != 0.5 else 0.25
    forge(saved, dict(contents, values=values))
    with pytest.raises(TableCorruptedError, match="content hash"):
        load_table(saved)
    document = metadata_of(contents)
    document["parameters"]["protected_radius"] = 3000.0
    forge(saved, with_metadata(contents, document, rehash=False))
    with pytest.raises(TableCorruptedError, match="content hash"):
        load_table(saved)


def test_inconsistent_but_rehashed_tables_are_refused(saved):
    _, contents = split(saved.read_bytes())
    document = metadata_of(contents)
    document["grid"]["axes"][0]["n"] = 25  # grid no longer matches the arrays
    forge(saved, with_metadata(contents, document))
    with pytest.raises(TableCorruptedError, match="values have shape"):
        load_table(saved)
    policy = contents["control_policy"].copy()
    policy[0, 0, 0, 0] = 7  # an action index that does not exist
    forge(saved, with_metadata(dict(contents, control_policy=policy), metadata_of(contents)))
    with pytest.raises(TableCorruptedError, match="indices"):
        load_table(saved)
    values = contents["values"].copy()
    values[0, 0, 0, 0] = np.nan
    forge(saved, with_metadata(dict(contents, values=values), metadata_of(contents)))
    with pytest.raises(TableCorruptedError, match="finite"):
        load_table(saved)
    forge(
        saved,
        with_metadata(
            {k: v for k, v in contents.items() if k != "adversary_policy"}, metadata_of(contents)
        ),
    )
    with pytest.raises(TableCorruptedError, match="missing"):
        load_table(saved)


def test_mismatched_tables_are_refused(table, saved):
    with pytest.raises(TableMismatchError, match="problem"):
        load_table(saved, expected_problem="weather-cs2")
    other = dict(table.parameters, sigma_reading="brownian", wind_displacement_std=230.8)
    with pytest.raises(TableMismatchError, match="wind_displacement_std"):
        load_table(saved, expected_parameters=other)
    _, contents = split(saved.read_bytes())
    document = dict(metadata_of(contents), library_version="2.0.0")
    forge(saved, with_metadata(contents, document))
    with pytest.raises(TableMismatchError, match="written by atm_reach 2.0.0"):
        load_table(saved)
    _, contents = split(saved.read_bytes())
    forge(saved, contents, version=9)
    with pytest.raises(TableMismatchError, match="format version"):
        load_table(saved)


def test_foreign_files_are_refused(tmp_path):
    path = tmp_path / "not_a_table.atmr"
    with open(path, "wb") as stream:  # a plain .npz is not a table
        np.savez(stream, values=np.zeros(3))
    with pytest.raises(TableCorruptedError, match="magic"):
        load_table(path)
    with pytest.raises(TableCorruptedError, match="cannot read"):
        load_table(tmp_path / "missing.atmr")
    forge(path, {"values": np.zeros(3)})
    with pytest.raises(TableCorruptedError, match="missing"):
        load_table(path)
    path.write_bytes(HEADER.pack(b"ATMREACH", 1, 5, hashlib.sha256(b"hello").digest()) + b"hello")
    with pytest.raises(TableCorruptedError, match="archive"):
        load_table(path)


def test_vectorised_query(table):
    lookup = PolicyLookup(table)
    grid = table.grid
    rng = np.random.default_rng(5)
    lo = np.array([grid.axes[0].lo, grid.axes[1].lo, -7.0])
    hi = np.array([grid.axes[0].hi, grid.axes[1].hi, 7.0])
    states = lo + (hi - lo) * rng.random((500, 3))
    steps = rng.integers(0, 4, 500)
    answer = lookup.query(states, steps)
    assert answer.in_domain.all() and answer.valid.all()
    # Independent evaluation: nearest node in x1, x2 (CELL), linear in the periodic heading
    # (LINEAR).
    x1 = np.argmin(np.abs(states[:, :1] - grid.points(0)[None]), axis=1)
    x2 = np.argmin(np.abs(states[:, 1:2] - grid.points(1)[None]), axis=1)
    headings = grid.points(2)
    expected = np.empty(500)
    for i in range(500):
        profile = table.values[steps[i], x1[i], x2[i]]
        expected[i] = np.interp(
            np.mod(states[i, 2], 2 * np.pi),
            np.append(headings, 2 * np.pi),
            np.append(profile, profile[0]),
        )
    np.testing.assert_allclose(answer.probability, expected, atol=1e-6)
    nearest = grid.nearest_index(states)
    for i in range(500):
        want = -1 if steps[i] == 0 else table.control_policy[steps[i] - 1][tuple(nearest[i])]
        assert answer.maneuver[i] == want
    has = answer.maneuver >= 0
    np.testing.assert_allclose(
        answer.action[has, 0], table.control_actions[answer.maneuver[has], 0]
    )
    assert np.all(np.isnan(answer.action[~has]))


def test_query_flags_bad_input(table):
    lookup = PolicyLookup(table)
    states = np.array(
        [
            [8000.0, 3000.0, 1.0],
            [np.nan, 0.0, 0.0],
            [50_000.0, 0.0, 0.0],
            [5000.0, -12_000.0, 1.0],
            [5000.0, 1000.0, np.inf],
        ]
    )
    answer = lookup.query(states, np.array([2, 2, 2, 2, 2]))
    np.testing.assert_array_equal(answer.in_domain, [True, False, False, False, False])
    np.testing.assert_array_equal(answer.valid, [True, False, True, True, False])
    assert np.isfinite(answer.probability[0]) and np.all(np.isnan(answer.probability[1:]))
    assert np.all(answer.maneuver[1:] == -1)
    out_of_range = lookup.query(states[:1].repeat(3, 0), np.array([-1, 4, 1.5]))
    assert not out_of_range.valid.any() and np.all(np.isnan(out_of_range.probability))
    empty = lookup.query(np.zeros((0, 3)), 1)
    assert empty.probability.shape == (0,) and empty.maneuver.shape == (0,)
    with pytest.raises(ValueError):
        lookup.query(np.zeros((3, 2)), 1)
    reply = lookup.adversary_reply(states, np.zeros(5, dtype=int), 2)
    assert reply[0] in (0, 1, 2) and np.all(reply[1:] == -1)
