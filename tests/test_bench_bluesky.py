"""The BlueSky arm of the conflict-resolution benchmark (benchmarks/_bluesky.py,
benchmarks/bluesky_arm.py).

The helpers are tested everywhere; the flight itself only where BlueSky's venv already
exists (``python benchmarks/_bluesky.py --create-only`` builds it): the test suite never
creates it.
"""

from __future__ import annotations

import math
import pathlib
import sys

import pytest

pytestmark = [pytest.mark.unit, pytest.mark.slow]

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))

import _bluesky  # noqa: E402

KT = _bluesky.KT


def test_settings_cfg_overrides_come_last_and_data_paths_are_left_alone(tmp_path):
    """The appended values win over default.cfg's; a cache path BlueSky would ask about on stdin is
    not used."""
    default = "prefer_compiled = True\nsimdt = 0.05\ncache_path = 'cache'\n"
    text = _bluesky.settings_cfg(
        default,
        sim_dt_s=1.0,
        protected_radius_m=9260.0,
        zone_half_height_m=304.8,
        lookahead_s=300.0,
        cache_dir=tmp_path / "navcache",
    )
    values: dict = {}
    exec(text, values)  # BlueSky executes its settings file the same way
    assert values["prefer_compiled"] is False
    assert values["simdt"] == 1.0
    assert values["asas_pzr"] == pytest.approx(5.0)
    assert values["asas_pzh"] == pytest.approx(1000.0)
    assert values["enabled_plugins"] == []
    assert values["cache_path"] == str(tmp_path / "navcache")
    text = _bluesky.settings_cfg(
        default,
        sim_dt_s=1.0,
        protected_radius_m=9260.0,
        zone_half_height_m=304.8,
        lookahead_s=300.0,
        cache_dir=pathlib.Path("/srv/data/cache"),
    )
    values = {}
    exec(text, values)
    assert values["cache_path"] == "cache"


def test_geometry_helpers():
    """Straight-line CPA of the offset head-on check, and the sampled minimum distance between
    samples."""
    head_on, crossing = _bluesky.verification_encounters(offset_m=2000.0, delay_s=10.0)
    distance, when = _bluesky.straight_line_cpa(*head_on["aircraft"])
    assert distance == pytest.approx(2000.0)
    assert when == pytest.approx(480.0)
    distance, when = _bluesky.straight_line_cpa(*crossing["aircraft"])
    assert distance == pytest.approx(450.0 * KT * 10.0 / math.sqrt(2.0))
    assert when == pytest.approx(485.0)
    a = {"t": [0.0, 1.0], "e": [0.0, 0.0], "n": [0.0, 0.0]}
    b = {"t": [0.0, 1.0], "e": [-50.0, 50.0], "n": [10.0, 10.0]}
    assert _bluesky.minimum_distance(a, b) == pytest.approx((10.0, 0.5))


def test_bad_encounters_are_refused_before_bluesky_runs():
    good = _bluesky.verification_encounters()[0]
    bad = {**good, "aircraft": [{**good["aircraft"][0], "callsign": "1ABC"}]}
    with pytest.raises(ValueError, match="callsign"):
        _bluesky.run_bluesky_encounters(
            [bad], protected_radius_m=9260.0, duration_s=10.0, python="/nonexistent"
        )
    with pytest.raises(ValueError, match="divide"):
        _bluesky.run_bluesky_encounters(
            [good], protected_radius_m=9260.0, duration_s=10.0, sim_dt_s=0.3, python="/nonexistent"
        )


def test_missing_venv_gives_none_and_a_reason_without_creating_it(tmp_path, monkeypatch, capsys):
    venv = tmp_path / "no-venv"
    monkeypatch.setenv("ATM_BENCH_BLUESKY_VENV", str(venv))
    monkeypatch.delenv("ATM_BENCH_BLUESKY_PYTHON", raising=False)
    result = _bluesky.run_bluesky_encounters(
        _bluesky.verification_encounters(),
        protected_radius_m=9260.0,
        duration_s=10.0,
        create_venv=False,
    )
    assert result is None
    assert "no complete BlueSky venv" in _bluesky.last_reason
    assert "skipped" in capsys.readouterr().out
    assert not venv.exists()


def _existing_bluesky() -> str | None:
    return _bluesky.bluesky_python(create=False)


@pytest.mark.skipif(
    _existing_bluesky() is None,
    reason="BlueSky's venv is not built (python benchmarks/_bluesky.py --create-only)",
)
def test_bluesky_resolves_a_head_on_conflict_with_both_aircraft_and_flies_a_clear_pair_straight():
    """MVP: both aircraft turn, the pair stays >= 9 km apart and goes back to its route; a clear
    pair is untouched."""
    head_on = _bluesky.verification_encounters(minutes=4.0)[0]
    clear = _bluesky.verification_encounters(minutes=4.0, offset_m=30e3)[0]
    clear["id"] = "clear"
    result = _bluesky.run_bluesky_encounters(
        [head_on, clear], protected_radius_m=9260.0, duration_s=700.0, create_venv=False
    )
    assert result is not None, _bluesky.last_reason
    assert result["bluesky_version"] == "1.1.1"
    flown = {e["id"]: e for e in result["encounters"]}

    resolved = flown["head_on"]
    tracks = resolved["tracks"]
    assert set(tracks) == {"EAST1", "WEST2"}
    assert len(tracks["EAST1"]["t"]) == 701 and tracks["EAST1"]["t"][-1] == pytest.approx(700.0)
    assert resolved["resolution_commands"] == {"EAST1": 1, "WEST2": 1}
    # 480 s to go, 300 s look-ahead: flagged at once
    assert resolved["conflict_start_s"] == pytest.approx(0.0)
    distance, _ = _bluesky.minimum_distance(tracks["EAST1"], tracks["WEST2"])
    assert distance >= 9000.0
    for callsign, route_yaw in (("EAST1", 0.0), ("WEST2", math.pi)):
        yaw = tracks[callsign]["heading"]
        # it turned
        assert max(abs(math.remainder(h - route_yaw, 2 * math.pi)) for h in yaw) > math.radians(
            3.0
        )
        # and came back
        assert abs(math.remainder(yaw[-1] - route_yaw, 2 * math.pi)) < math.radians(0.1)
        assert abs(tracks[callsign]["tas"][0] - 450.0 * KT) < 1.0 * KT
    assert resolved["decision_time_s_per_pair"] > 0.0

    untouched = flown["clear"]
    assert untouched["conflict_start_s"] is None
    assert untouched["resolution_commands"] == {"EAST1": 0, "WEST2": 0}
    distance, when = _bluesky.minimum_distance(
        untouched["tracks"]["EAST1"], untouched["tracks"]["WEST2"]
    )
    geometric, t_geometric = _bluesky.straight_line_cpa(*clear["aircraft"])
    assert distance == pytest.approx(geometric, abs=100.0)
    assert when == pytest.approx(t_geometric, abs=1.0)
