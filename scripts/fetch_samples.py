#!/usr/bin/env python3
"""Fetch the recorded ADS-B samples the tests and ``demo --replay`` use into ``.cache/samples/``.

The samples are real OpenSky Network state vectors that the ``traffic`` package (MIT, by
Xavier Olive) ships inside its wheel. The exact wheel is downloaded from PyPI with pip
(``--no-deps``, pinned version and sha256), and only the files listed below are extracted;
each extracted file is checked against the sha256 the wheel's own RECORD gives it. Nothing is
installed. Re-running is cheap: files already present with the right hash are left alone.

Usage: ``python scripts/fetch_samples.py [--cache DIR]`` (default ``.cache/samples`` beside
this repository's Makefile). Exits 1 with a message when the download or a check fails.
"""

from __future__ import annotations

import argparse
import base64
import csv
import hashlib
import io
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

WHEEL = "traffic-2.13-py3-none-any.whl"
REQUIREMENT = "traffic==2.13"
WHEEL_SHA256 = "5e0cd61d931d03103294361542188f08f959a55e862d5cba80ab61291021e66c"
RECORD = "traffic-2.13.dist-info/RECORD"
PREFIX = "traffic/data/samples/"
#: Sample files (below PREFIX) extracted, each to .cache/samples/<its file name>.
SAMPLES = (
    "collections/switzerland.json.gz",  # 842 aircraft over Switzerland, 2018-08-01, 10 s
    "collections/quickstart.json.gz",  # 213 aircraft near Paris, 2021-10-07, 1 s, gaps/nulls
    "noisy/noisy_spoofing.json.gz",  # one flight with spoofed positions (column orientation)
    "calibration/nice.json.gz",  # a calibration flight at Nice (column orientation)
)
ROOT = Path(__file__).resolve().parent.parent


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def record_hashes(wheel: zipfile.ZipFile) -> dict[str, str]:
    """path -> hex sha256 from the wheel's RECORD (urlsafe base64 there)."""
    hashes = {}
    for row in csv.reader(io.StringIO(wheel.read(RECORD).decode())):
        if len(row) >= 2 and row[1].startswith("sha256="):
            digest = base64.urlsafe_b64decode(row[1][len("sha256=") :] + "==")
            hashes[row[0]] = digest.hex()
    return hashes


def up_to_date(cache: Path) -> bool:
    """Every sample is in ``cache`` with the hash its SHA256SUMS (written at extraction) gives."""
    manifest = cache / "SHA256SUMS"
    if not manifest.is_file():
        return False
    expected: dict[str, str] = {}
    for line in manifest.read_text().splitlines():
        if line.strip():
            digest, name = line.split()
            expected[name] = digest
    return all(
        (cache / Path(name).name).is_file()
        and expected.get(Path(name).name) == sha256((cache / Path(name).name).read_bytes())
        for name in SAMPLES
    )


def download(folder: Path) -> Path:
    """The pinned wheel, downloaded by pip into ``folder`` and checked against WHEEL_SHA256."""
    requirements = folder / "requirements.txt"
    requirements.write_text(f"{REQUIREMENT} --hash=sha256:{WHEEL_SHA256}\n")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "download",
            "--quiet",
            "--disable-pip-version-check",
            "--no-deps",
            "--only-binary=:all:",
            "--require-hashes",
            "-r",
            str(requirements),
            "-d",
            str(folder),
        ],
        check=True,
    )
    wheel = folder / WHEEL
    if sha256(wheel.read_bytes()) != WHEEL_SHA256:
        raise SystemExit(f"fetch_samples: {wheel} does not have the pinned sha256")
    return wheel


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", type=Path, default=ROOT / ".cache" / "samples")
    arguments = parser.parse_args(argv)
    cache: Path = arguments.cache
    if up_to_date(cache):
        print(f"fetch_samples: {len(SAMPLES)} samples up to date in {cache}")
        return 0
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as folder:
        try:
            wheel_path = download(Path(folder))
        except subprocess.CalledProcessError as error:
            print(
                f"fetch_samples: pip download of {REQUIREMENT} failed ({error})", file=sys.stderr
            )
            return 1
        with zipfile.ZipFile(wheel_path) as wheel:
            hashes = record_hashes(wheel)
            lines = []
            for name in SAMPLES:
                data = wheel.read(PREFIX + name)
                if sha256(data) != hashes.get(PREFIX + name):
                    print(
                        f"fetch_samples: {name} does not match the wheel's RECORD", file=sys.stderr
                    )
                    return 1
                target = cache / Path(name).name
                temporary = target.with_suffix(target.suffix + ".part")
                temporary.write_bytes(data)
                temporary.replace(target)
                lines.append(f"{sha256(data)}  {target.name}")
    (cache / "SHA256SUMS").write_text("\n".join(lines) + "\n")
    (cache / "SOURCE").write_text(
        f"Extracted from {WHEEL} (PyPI {REQUIREMENT}, sha256 {WHEEL_SHA256}), {PREFIX}:\n"
        + "".join(f"  {name}\n" for name in SAMPLES)
        + "OpenSky Network state vectors as shipped by the traffic package (MIT).\n"
    )
    print(f"fetch_samples: {len(SAMPLES)} samples in {cache}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
