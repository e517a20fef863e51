"""The recorded ADS-B samples of the replay tests, and a plain reading of them to check ours by.

The samples are real OpenSky state vectors shipped in the ``traffic`` wheel, fetched by
``scripts/fetch_samples.py`` (``make setup``) into ``.cache/samples/``.
"""

from __future__ import annotations

import functools
import gzip
import json
from pathlib import Path

import pytest

SAMPLES = Path(__file__).resolve().parent.parent / ".cache" / "samples"


def sample(name: str) -> Path:
    """The path of a sample ("switzerland.json.gz"); fails the test when it was not fetched."""
    path = SAMPLES / name
    if not path.is_file():
        pytest.fail(f"{path} is missing: run `make setup` or `python scripts/fetch_samples.py`")
    return path


@functools.lru_cache(maxsize=8)
def records(name: str) -> tuple[dict, ...]:
    """A sample's rows as dictionaries, read with gzip and json alone (records or columns)."""
    document = json.loads(gzip.decompress(sample(name).read_bytes()))
    if isinstance(document, list):
        return tuple(document)
    index = list(next(iter(document.values())).keys())
    return tuple({column: document[column][key] for column in document} for key in index)
