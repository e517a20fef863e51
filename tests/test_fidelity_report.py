"""The committed fidelity report (docs/FIDELITY.md) matches what its script produces.

The script's ``--fast`` mode recomputes the fast rows (Example 3.2, the quadrotor's
iteration count, JFK seed 0) from the cores; every one of them must appear, identical, in
the committed report, so a change of model or default that moves a figure fails here until
the report is regenerated (``make fidelity``).
"""

from __future__ import annotations

import importlib.util
import pathlib
import sys

import pytest

pytestmark = [pytest.mark.unit, pytest.mark.slow]

ROOT = pathlib.Path(__file__).resolve().parents[1]
REPORT = ROOT / "docs" / "FIDELITY.md"


def _script():
    spec = importlib.util.spec_from_file_location("fidelity", ROOT / "benchmarks" / "fidelity.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["fidelity"] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_committed_report_matches_the_fast_rows(tmp_path):
    fidelity = _script()
    out = tmp_path / "fast.md"
    assert fidelity.main(["--fast", "--out", str(out)]) == 0
    fresh = fidelity.rows_by_key(out.read_text())
    committed = fidelity.rows_by_key(REPORT.read_text())
    assert set(fresh) == fidelity.fast_keys()
    for key, line in fresh.items():
        assert key in committed, f"{key} missing from {REPORT.name}; run make fidelity"
        assert committed[key] == line, f"{key} differs; run make fidelity"


def test_report_covers_every_figure_the_thesis_reports():
    committed = _script().rows_by_key(REPORT.read_text())
    for key in (
        "t21-euler",
        "t21-hs",
        "t22-ceiling",
        "t22-floor",
        "ex32-q1",
        "fig33",
        "wx-cs1-drift-per-minute",
        "wx-cs2-drift-per-minute",
        "quad-N",
        "jfk-ts",
        "jfk-final-holds",
        "jfk-delayed",
    ):
        assert key in committed, key
    # The ensemble rows come from the benchmark's results file once it has been run.
    if (ROOT / "benchmarks" / "results" / "bench_jfk_ensemble.json").exists():
        for key in ("jfk-ens-ts", "jfk-ens-final-holds", "jfk-ens-sensitivity"):
            assert key in committed, f"{key}: rerun make fidelity after the ensemble"
    else:
        assert "not computed yet" in committed["jfk-ensemble"]
    for key, line in committed.items():
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert len(cells) == 7 and all(cells), f"{key}: every column filled"
