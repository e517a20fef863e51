"""Unit tests of the online pieces of atm_trajectory: moving forecast cells and plan following.

Truths: closed-form positions of a cell drifting at constant velocity, the Minkowski
distance of a point from an ellipse found by dense boundary sampling, the geometry of a
straight track, and a receding-horizon shift that must reproduce the plan it came from.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from atm_common.weather import StormCell, ellipse_shape_matrix
from atm_trajectory.forecast import (
    CellTrack,
    cell_tracks,
    clearance,
    encounter_obstacles,
    quadratic_forms,
)
from atm_trajectory.guidance import ALTITUDE, HEADING, SPEED, GuidanceSettings, PlanFollower

pytestmark = pytest.mark.unit

KM = 1000.0
SEMI_AXES = (21.1 * KM, 7.2 * KM)


def drifting_track(drift=(0.0, 7.7), diffusion=0.0, radius=8.0 * KM, issue=1000.0) -> CellTrack:
    times = issue + 300.0 * np.arange(7)
    cells = [
        [
            StormCell(
                cell_id=4,
                center=np.array([0.0, 0.0]) + np.asarray(drift) * (t - issue),
                altitude=11000.0,
                shape_matrix=ellipse_shape_matrix(SEMI_AXES, 0.0),
                drift=np.asarray(drift, dtype=float),
                diffusion=diffusion * np.eye(2),
                rotation_bound=0.0,
                protected_radius=radius,
                vertical_semi_axis=0.0,
            )
        ]
        for t in times
    ]
    return cell_tracks(times, cells, issue_time=issue)[0]


def distance_from_ellipse(point: np.ndarray, center: np.ndarray) -> float:
    angles = np.linspace(0.0, 2.0 * np.pi, 20000, endpoint=False)
    boundary = center + np.stack(
        [SEMI_AXES[0] * np.cos(angles), SEMI_AXES[1] * np.sin(angles)], axis=1
    )
    return float(np.min(np.hypot(*(boundary - point).T)))


def test_cell_track_interpolates_and_extrapolates_the_drift():
    track = drifting_track()
    # inside, beyond and before the horizon
    for t in (1000.0, 1150.0, 2500.0, 2800.0, 4000.0, 500.0):
        np.testing.assert_allclose(
            track.center_at(np.array([t]))[0], [0.0, 7.7 * (t - 1000.0)], atol=1e-6
        )
    assert track.wander(1000.0) == 0.0


def test_inflated_cell_contains_the_protected_zone_and_no_more_than_needed():
    track = drifting_track(drift=(0.0, 0.0))
    rng = np.random.default_rng(3)
    angles = rng.uniform(0, 2 * np.pi, 400)
    # Points exactly at the protected radius from the ellipse (outward normal offsets of boundary
    # points).
    boundary = np.stack([SEMI_AXES[0] * np.cos(angles), SEMI_AXES[1] * np.sin(angles)], axis=1)
    normal = boundary / np.array(SEMI_AXES) ** 2
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    ring = boundary + 8.0 * KM * normal * 0.999
    q = quadratic_forms(
        track, np.full(len(ring), 1000.0), np.column_stack([ring, np.full(len(ring), 11000.0)])
    )
    assert np.all(q < 1.0), "every point within the protected radius is inside the inflated cell"
    # The outer ellipsoid is conservative but not wildly so: points 30 % beyond the radius are
    # outside.
    far = boundary + 8.0 * KM * 1.3 * normal
    q_far = quadratic_forms(
        track, np.full(len(far), 1000.0), np.column_stack([far, np.full(len(far), 11000.0)])
    )
    assert np.mean(q_far > 1.0) > 0.9


def test_encounter_and_clearance_against_the_closed_form_drift():
    """A path along y = 9 km eastwards at 200 m/s, a cell drifting north at 10 m/s from the origin:
    clearance and the encounter cell must match a brute-force evaluation with the exact centre."""
    track = drifting_track(drift=(0.0, 10.0), radius=0.0)
    times = 1000.0 + np.arange(0.0, 3000.0, 5.0)
    outcomes = set()
    # when the path passes x = 0 [s after issue]
    for crossing in (50.0, 150.0, 400.0, 900.0, 1700.0, 2500.0):
        positions = np.column_stack(
            [
                200.0 * (times - 1000.0 - crossing),
                np.full(times.size, 9.0 * KM),
                np.full(times.size, 11000.0),
            ]
        )
        centre_y = 10.0 * (times - 1000.0)
        exact = (positions[:, 0] / SEMI_AXES[0]) ** 2 + (
            (positions[:, 1] - centre_y) / SEMI_AXES[1]
        ) ** 2
        check = clearance([track], times, positions)
        assert check.clear == bool(np.all(exact >= 1.0))
        assert check.smallest_form == pytest.approx(float(np.min(exact)), rel=1e-6)
        if not check.clear:
            assert check.first_violation == pytest.approx(times[np.argmax(exact < 1.0)])
        outcomes.add(check.clear)
        obstacle = encounter_obstacles([track], times, positions, corridor=1e6)[0]
        np.testing.assert_allclose(
            obstacle.center[:2], [0.0, centre_y[np.argmin(exact)]], atol=1e-6
        )
    assert outcomes == {True, False}, "the cases cover both a clear and a blocked path"


def test_corridor_leaves_far_cells_out_and_margin_grows_with_lead_time():
    track = drifting_track(drift=(0.0, 0.0), diffusion=16667.0)
    times = 1000.0 + np.arange(0.0, 1800.0, 10.0)
    far_path = np.column_stack(
        [
            np.linspace(-200 * KM, 200 * KM, times.size),
            np.full(times.size, 150 * KM),
            np.full(times.size, 11000.0),
        ]
    )
    assert encounter_obstacles([track], times, far_path, corridor=50 * KM) == ()
    assert len(encounter_obstacles([track], times, far_path, corridor=200 * KM)) == 1
    assert track.wander(1000.0 + 480.0) == pytest.approx(math.sqrt(16667.0 * 480.0))
    plain = track.obstacle_at(1480.0, 0.0)
    wide = track.obstacle_at(1480.0, 2.0)
    assert np.all(
        np.linalg.eigvalsh(wide.shape_matrix[:2, :2])
        < np.linalg.eigvalsh(plain.shape_matrix[:2, :2])
    )


def test_invalid_tracks_are_refused():
    with pytest.raises(ValueError):
        CellTrack(
            1, np.array([0.0, 0.0]), np.zeros((2, 2)), np.tile(np.eye(2), (2, 1, 1)), 0.0, 0.0, 0.0
        )
    with pytest.raises(ValueError):
        CellTrack(1, np.array([0.0]), np.array([[math.nan, 0.0]]), np.eye(2)[None], 0.0, 0.0, 0.0)


def straight_plan(heading: float = 0.0, speed: float = 230.0, duration: float = 600.0):
    times = np.arange(0.0, duration + 1e-9, 10.0)
    direction = np.array([math.cos(heading), math.sin(heading)])
    positions = np.column_stack([times[:, None] * speed * direction, np.full(times.size, 11000.0)])
    return times, positions, np.full(times.size, heading), np.full(times.size, speed)


def test_follower_locates_the_aircraft_and_corrects_towards_the_track():
    times, positions, headings, speeds = straight_plan()
    follower = PlanFollower(
        100.0, times, positions, headings, speeds, GuidanceSettings(capture_distance=5000.0)
    )
    # before its start
    assert follower.instructions(50.0, np.array([0.0, 0.0, 11000.0]), vertical=False) == []
    track = follower.locate(np.array([23000.0, 2000.0]))
    assert track.plan_time == pytest.approx(100.0 + 100.0) and track.cross_track == pytest.approx(
        2000.0
    )
    due = {
        i.kind: i.value
        for i in follower.instructions(200.0, np.array([23000.0, 2000.0, 11000.0]), False)
    }
    # turn right, back to the track
    assert due[HEADING] == pytest.approx(-math.atan2(2000.0, 5000.0))
    assert due[SPEED] == pytest.approx(230.0) and ALTITUDE not in due
    # Nothing new within the dead bands; the same instruction again after the refresh period.
    assert follower.instructions(205.0, np.array([24150.0, 2000.0, 11000.0]), False) == []
    again = follower.instructions(270.0, np.array([24150.0, 2000.0, 11000.0]), False)
    assert {i.kind for i in again} == {HEADING, SPEED}
    # Right of the track: a left correction, bounded.
    far_right = follower.instructions(300.0, np.array([46000.0, -40000.0, 11000.0]), False)
    assert {i.kind: i.value for i in far_right}[HEADING] == pytest.approx(math.radians(30.0))


def test_follower_reads_a_turn_ahead_and_wraps_headings():
    times = np.arange(0.0, 301.0, 10.0)
    headings = np.where(times < 150.0, math.pi - 0.05, -math.pi + 0.05)  # across the +-pi cut
    positions = np.zeros((times.size, 3))
    for k in range(1, times.size):
        positions[k, :2] = positions[k - 1, :2] + 10.0 * 230.0 * np.array(
            [math.cos(headings[k - 1]), math.sin(headings[k - 1])]
        )
    follower = PlanFollower(0.0, times, positions, headings, np.full(times.size, 230.0))
    at = positions[14]
    heading = {i.kind: i.value for i in follower.instructions(140.0, at, False)}[HEADING]
    assert abs(abs(heading) - math.pi) < 0.1 and -math.pi < heading <= math.pi


@pytest.mark.slow
def test_receding_horizon_replan_reproduces_the_tail_of_the_plan():
    """Bellman: with nothing changed, the plan from the planned state 300 s in is the rest of the
    plan."""
    from atm_trajectory.cases import case_study
    from atm_trajectory.planner import AircraftState, TrajectoryPlanner

    case = case_study(1)
    planner = TrajectoryPlanner(case.settings)
    plan = planner.plan(case.initial, case.goal, case.wind, case.obstacles)
    assert plan.ok, plan.message
    k = int(np.searchsorted(plan.sample_times, 300.0))
    elapsed = float(plan.sample_times[k])
    later = AircraftState(
        plan.positions[k], float(plan.airspeeds[k]), float(plan.headings[k]), float(plan.masses[k])
    )
    modes, guess = planner.shifted_guess(plan, elapsed)
    assert guess.durations.sum() == pytest.approx(plan.final_time - elapsed, abs=1e-6)
    replan = planner.plan(
        later, case.goal, case.wind, case.obstacles, previous=plan, elapsed=elapsed
    )
    assert replan.ok, replan.message
    assert replan.final_time == pytest.approx(plan.final_time - elapsed, rel=0.02)
    tail = np.array(
        [
            np.interp(replan.sample_times + elapsed, plan.sample_times, plan.positions[:, c])
            for c in range(2)
        ]
    ).T
    assert np.max(np.hypot(*(replan.positions[:, :2] - tail).T)) < 1.5 * KM
    first_iteration = replan.iterations[0]
    assert first_iteration.stage1_iterations <= 40
