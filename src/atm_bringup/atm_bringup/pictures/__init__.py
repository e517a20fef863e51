"""Pictures of a recorded run, read from its bag (rosbag2 folder or ``.mcap`` file) with rosbags.

``render(bag, out_dir)`` writes up to three PNGs and returns the paths written. Each drawing
function also returns what it drew (``ConflictsDrawing``, ``TrajectoryDrawing``,
``RunwayDrawing``), so that a picture can be checked against the recording and the run's
summary.

* ``conflicts.png`` (:mod:`.conflicts`): slices of the conflict-probe table
  (``atm_reach.models.probe``: the probability that a pair loses separation within the
  look-ahead if both keep their velocities) over its coordinates u (distance to go to the
  closest approach) and w (signed miss distance), one panel per pair at that pair's closing
  speed c, with the pair's track from ``/aircraft_states`` in the same coordinates (its
  (u, w) from the relative position and the velocity of each aircraft's heading and true
  airspeed, as reach_avoid computes them). Every conflict of the run is drawn: a pair that
  got a resolution advisory or was advised with a probability above ``alert_threshold``
  (what the demo's ``summary.json`` lists under ``conflicts``), most dangerous first; other
  advised pairs fill the panels up to ``MAX_PAIRS``. Without advisories, the en-route pairs
  that came within ``CONFLICT_RANGE`` of each other. A panel's c is the pair's at its first
  resolution advisory (the state the node decided on; without one, at its first advisory of
  its highest probability, and without advisories at its first common state). A vector
  changes c and (u, w) at once: the track jumps (dotted) away from the high-probability
  band, then is read against a slightly different slice.
* ``trajectory.png`` (:mod:`.trajectory`): every plan of ``/trajectory/plan`` for the
  aircraft of the latest one, the latest bold, each named with the forecast it was made from
  (the forecast id of its first publication: a plan found clear of a later forecast is
  published again with that id, which the legend adds); the cells of the latest plan's
  forecast at each lead time, fading; each of those cells at the moment the latest plan
  passes closest to it (in the cell's metric), with its protected ring (the Minkowski sum of
  the ellipse and a disc) and the clearance; the plan's goal; the true cells
  (``/weather/truth``) at the plan's start and end; and the own ship's flown path over the
  time the plans cover (``FLOWN_MARGIN`` either side), on which the axes are framed.
  Without a plan it shows the weather and the en-route aircraft that flew near it.
* ``runway.png`` (:mod:`.runway`): the latest feasible ``/runway/schedule``: nominal and
  planned landing time of every aircraft, its runway and holds, the switch time and window;
  beneath it, the cost J(t_s) (Problem 5.8's objective) of every candidate switch time of the
  re-solve that chose the switch (the schedule's ``candidate_switch_times`` and
  ``candidate_costs``: the latest feasible schedule that weighed more than one), its choice
  starred; and the switch time chosen at each re-solve of the run.

A picture whose topics are missing from the bag is skipped with a log line; a missing
or unreadable conflict-probe table (or a table of another kind) leaves the slice out and
draws the tracks alone. Figures are drawn on matplotlib's Agg canvas without pyplot (no
display, no global state).

Command line: ``pictures BAG [--out DIR] [--conflict-table FILE] [--alert-threshold P]
[--closing-speed KT]`` (``ros2 run atm_bringup pictures ...`` on a ROS 2 install).
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from .common import KNOT, LOG, Recording, Tracks, clock, seconds
from .conflicts import (
    DEFAULT_TABLE,
    ConflictPair,
    ConflictsDrawing,
    conflict_pairs,
    render_conflicts,
)
from .runway import RunwayDrawing, render_runway
from .trajectory import (
    PlanDrawn,
    RingDrawn,
    TrajectoryDrawing,
    distinct_plans,
    ellipse_outline,
    render_trajectory,
)

__all__ = [
    "ConflictPair",
    "ConflictsDrawing",
    "PlanDrawn",
    "Recording",
    "RingDrawn",
    "RunwayDrawing",
    "Tracks",
    "TrajectoryDrawing",
    "clock",
    "conflict_pairs",
    "distinct_plans",
    "draw",
    "ellipse_outline",
    "main",
    "render",
    "render_conflicts",
    "render_runway",
    "render_trajectory",
    "seconds",
]


def draw(
    bag: Path,
    out_dir: Path,
    conflict_table: Path | None = None,
    alert_threshold: float | None = None,
    closing_speed: float | None = None,
) -> dict[str, ConflictsDrawing | TrajectoryDrawing | RunwayDrawing]:
    """Write the pictures of a recording into ``out_dir``; what each drew, by file name.

    Args:
        bag: rosbag2 folder or ``.mcap`` file.
        out_dir: folder for the PNGs (created if missing).
        conflict_table: conflict-probe table file; None = ~/.cache/atm_reach/probe.atmr.
        alert_threshold: reach_avoid's alert_threshold of the run (which advised pairs are
            conflicts); None = its default.
        closing_speed: closing speed of the conflict slice [m/s]; None = chosen from the pairs.

    Returns:
        {"conflicts.png": ..., "trajectory.png": ..., "runway.png": ...} in that order, skipped
        pictures left out.

    Raises:
        ValueError: the bag cannot be read.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    recording = Recording(Path(bag))
    drawn: dict = {}
    try:
        LOG.info("reading %s: %s", bag, ", ".join(sorted(recording.topics())) or "no messages")
        tracks = Tracks.from_recording(recording)
        for name, make in (
            (
                "conflicts.png",
                lambda p: render_conflicts(
                    recording, tracks, p, conflict_table, closing_speed, alert_threshold
                ),
            ),
            ("trajectory.png", lambda p: render_trajectory(recording, tracks, p)),
            ("runway.png", lambda p: render_runway(recording, p)),
        ):
            try:
                result = make(out_dir / name)
            # one picture failing must not cost the others
            except Exception as error:  # noqa: BLE001
                LOG.error("%s failed: %s: %s", name, type(error).__name__, error)
                continue
            if result is not None:
                drawn[name] = result
    finally:
        recording.close()
    return drawn


def render(
    bag: Path,
    out_dir: Path,
    conflict_table: Path | None = None,
    alert_threshold: float | None = None,
    closing_speed: float | None = None,
) -> list[Path]:
    """The PNGs :func:`draw` writes, in the order conflicts, trajectory, runway (skipped ones left
    out)."""
    return [
        drawing.path
        for drawing in draw(bag, out_dir, conflict_table, alert_threshold, closing_speed).values()
    ]


def main(argv: list[str] | None = None) -> None:
    """Entry point of ``pictures BAG [--out DIR] ...``."""
    parser = argparse.ArgumentParser(prog="pictures", description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, help="rosbag2 folder or .mcap file")
    parser.add_argument(
        "--out", type=Path, help="folder for the PNGs (default: the folder holding the bag)"
    )
    parser.add_argument(
        "--conflict-table", type=Path, help=f"conflict-probe table file (default: {DEFAULT_TABLE})"
    )
    parser.add_argument(
        "--alert-threshold",
        type=float,
        help="reach_avoid's alert_threshold of the run: advised pairs above it are conflicts "
        "(default: the node's default)",
    )
    parser.add_argument(
        "--closing-speed",
        type=float,
        help="closing speed of the conflict slice [kt] (default: "
        "the most dangerous pair's when it was most endangered)",
    )
    arguments = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[pictures] %(message)s", stream=sys.stdout)
    out = arguments.out or arguments.bag.resolve().parent
    try:
        written = render(
            arguments.bag,
            out,
            arguments.conflict_table,
            arguments.alert_threshold,
            None if arguments.closing_speed is None else arguments.closing_speed * KNOT,
        )
    except ValueError as error:
        LOG.error("%s", error)
        sys.exit(2)
    LOG.info("%d pictures in %s", len(written), out.resolve())
    sys.exit(0)
