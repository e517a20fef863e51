"""Pictures of a recorded run, read from its bag (rosbag2 folder or ``.mcap`` file) with rosbags.

``render(bag, out_dir)`` writes up to three PNGs and returns the paths written:

* ``conflicts.png``: slices of the conflict-probe table (``atm_reach.models.probe``: the
  probability that a pair loses separation within the look-ahead if both keep their
  velocities) over its coordinates u (distance to go to the closest approach) and w
  (signed miss distance), one panel per conflict pair at that pair's closing speed c, with
  the pair's track from ``/aircraft_states`` drawn in the same coordinates (its (u, w) from
  the relative position and the velocity of each aircraft's heading and true airspeed, as
  reach_avoid computes them). The pairs are the ones ``/conflict_advisories`` advised
  (highest collision probability first, at most ``MAX_PAIRS``) or, without advisories, the
  en-route pairs that came within ``CONFLICT_RANGE`` of each other. A panel's c is the
  pair's at its first resolution advisory (the state the node decided on; without one, at
  its first advisory of its highest probability, and without advisories at its first common
  state), on that exact c (the table is interpolated in c). A vector changes c and (u, w)
  at once: the track jumps (dotted) away from the high-probability band, then is read
  against a slightly different slice.
* ``trajectory.png``: the planned trajectories of ``/trajectory/plan`` (the latest
  bold), the own ship's flown path from ``/aircraft_states`` and the storm cells in km
  ENU: the forecast the latest plan was made against (``/weather/forecast``: each
  cell's ellipse (x - c)^T M (x - c) <= 1 at every lead time, fading with lead time, and
  its protected-radius ring, the Minkowski sum of the ellipse and a disc) and the truth
  (``/weather/truth``) at the plan's start and end. Without a plan it shows the weather and
  the en-route aircraft that flew near it.
* ``runway.png``: the latest ``/runway/schedule``: nominal and planned landing time of
  every aircraft, its runway and holds, the switch time and window; and the cost of the
  switch time J(t_s) (the Problem 5.8 objective, section 5.3). ``atm_msgs/RunwaySchedule``
  carries the chosen switch time but not J(t_s) (the runway manager has it as
  ``RunwayPlan.switch_times``/``switch_costs``; two ``float64[]`` fields would carry it), so
  J(t_s) is computed here by ``atm_runway.sweep_switch_times`` from the scenario's flight
  plans over the schedule's switch window: the static Stage 2 of section 5.3 on the same
  configurations, not the receding-horizon re-solve from live traffic the node ran.
  It needs the scenario the run used (``scenario``, ``seed``; default the embedded
  default scenario, seed 0) and is left out, with a note, when the scenario's arrivals
  are not the schedule's.

A picture whose topics are missing from the bag is skipped with a log line; a missing
or unreadable conflict-probe table (or a table of another kind) leaves the slice out and
draws the tracks alone.
Figures are drawn on matplotlib's Agg canvas without pyplot (no display, no global state).

Command line: ``pictures BAG [--out DIR] [--conflict-table FILE] [--scenario FILE]
[--seed N] [--closing-speed KT]`` (``ros2 run atm_bringup pictures ...`` on a ROS 2 install).
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

LOG = logging.getLogger("atm_bringup.pictures")

KM = 1000.0
MINUTE = 60.0
DEFAULT_TABLE = Path.home() / ".cache" / "atm_reach" / "probe.atmr"
KNOT = 1852.0 / 3600.0
CONFLICT_RANGE = 20_000.0       # [m] en-route pairs closer than this are conflict pairs (without advisories)
VERTICAL_SEPARATION = 300.0     # [m] the reach node's default: pairs further apart vertically are not pairs
MAX_PAIRS = 6                   # relative trajectories drawn
WEATHER_NEIGHBOURHOOD = 60_000.0  # [m] aircraft flying closer than this to a cell centre are drawn (no plan)
EN_ROUTE_MODES = (1, 2, 3, 7)   # AircraftState CONTROL_SPEED, CONTROL_HEADING, CONTROL_ALTITUDE, LATERAL_NAVIGATION
RESOLUTION_ADVISORY = 2         # ConflictAdvisory alert level
JUMP = 2_000.0                  # [m] a track step longer than this in (u, w) is a jump (a vector, a waypoint)
DPI = 110


def _seconds(stamp: Any) -> float:
    """builtin_interfaces/Time -> seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def _clock(seconds: float) -> str:
    """Seconds since midnight -> "HH:MM" (to the nearest minute)."""
    total = int(round(seconds / MINUTE))
    return f"{total // 60 % 24:02d}:{total % 60:02d}"


def _figure(width: float, height: float, layout: str | None = "constrained"):
    """A matplotlib figure on the Agg canvas (width, height [in]): no pyplot state, no display needed."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), layout=layout)
    FigureCanvasAgg(figure)
    return figure


def _clock_axis(axis, low: float, high: float) -> None:
    """Ticks on whole minutes of sim time, labelled HH:MM, at most about ten of them."""
    from matplotlib.ticker import FuncFormatter, MultipleLocator

    span = max(high - low, MINUTE)
    step = next((m for m in (1, 2, 5, 10, 15, 30, 60, 120, 240) if span / (m * MINUTE) <= 10), 480) * MINUTE
    axis.set_major_locator(MultipleLocator(step))
    axis.set_major_formatter(FuncFormatter(lambda value, _: _clock(value)))


# --------------------------------------------------------------------------- reading
class Recording:
    """A bag's messages, deserialized with the message definitions stored in the bag.

    Args:
        path: rosbag2 folder or ``.mcap`` file.

    Raises:
        ValueError: the bag cannot be opened (the reason in the message).
    """

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag2 import Reader
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        try:
            self.reader = Reader(path)
            self.reader.open()
        except Exception as error:  # noqa: BLE001 -- rosbags raises several kinds for a bad bag
            raise ValueError(f"cannot read bag {path}: {type(error).__name__}: {error}") from None
        self.typestore = get_typestore(Stores.EMPTY)
        fallback = get_typestore(Stores.ROS2_JAZZY)
        for connection in self.reader.connections:
            if connection.msgtype in self.typestore.fielddefs:
                continue
            try:
                types = get_types_from_msg(connection.msgdef.data, connection.msgtype) if connection.msgdef.data \
                    else {connection.msgtype: fallback.fielddefs[connection.msgtype]}
                self.typestore.register({k: v for k, v in types.items() if k not in self.typestore.fielddefs})
            except Exception as error:  # noqa: BLE001 -- an undecodable topic is left out, not fatal
                LOG.info("%s (%s): no usable message definition (%s); topic ignored", connection.topic,
                         connection.msgtype, error)
        self._cache: dict[str, list[tuple[float, Any]]] = {}

    def topics(self) -> set[str]:
        """Topics with at least one message."""
        return {c.topic for c in self.reader.connections if c.msgcount > 0}

    def messages(self, topic: str) -> list[tuple[float, Any]]:
        """(bag timestamp [s], message) of ``topic`` in time order; [] when absent or undecodable."""
        if topic not in self._cache:
            connections = [c for c in self.reader.connections
                           if c.topic == topic and c.msgtype in self.typestore.fielddefs]
            decoded = []
            if connections:
                for connection, stamp, data in self.reader.messages(connections=connections):
                    try:
                        decoded.append((stamp * 1e-9, self.typestore.deserialize_cdr(data, connection.msgtype)))
                    except Exception as error:  # noqa: BLE001 -- one damaged message does not spoil a picture
                        LOG.info("%s: a message at %.1f s does not decode (%s); skipped", topic, stamp * 1e-9, error)
            self._cache[topic] = decoded
        return self._cache[topic]

    def close(self) -> None:
        self.reader.close()


@dataclass(frozen=True)
class Tracks:
    """Every aircraft's recorded states.

    Attributes:
        times: callsign -> (T,) sim times of its states [s] (header stamps).
        states: callsign -> (T, 6): east [m], north [m], altitude [m], heading [rad], flight mode,
            true airspeed [m/s].
    """

    times: dict[str, np.ndarray]
    states: dict[str, np.ndarray]

    @classmethod
    def from_recording(cls, recording: Recording) -> "Tracks":
        rows: dict[str, list[tuple]] = defaultdict(list)
        for _, message in recording.messages("/aircraft_states"):
            stamp = _seconds(message.header.stamp)
            for aircraft in message.aircraft:
                p = aircraft.position
                rows[aircraft.callsign].append((stamp, p.x, p.y, p.z, aircraft.heading, aircraft.flight_mode,
                                                aircraft.true_airspeed))
        times, states = {}, {}
        for callsign, values in rows.items():
            array = np.array(values, dtype=float)
            order = np.argsort(array[:, 0], kind="stable")
            times[callsign], states[callsign] = array[order, 0], array[order, 1:]
        return cls(times, states)

    def en_route(self, callsign: str) -> tuple[np.ndarray, np.ndarray]:
        """(times (T,), states (T, 6)) of an aircraft while en route."""
        mask = np.isin(self.states[callsign][:, 4], EN_ROUTE_MODES)
        return self.times[callsign][mask], self.states[callsign][mask]


# --------------------------------------------------------------------------- conflicts
@dataclass(frozen=True)
class ConflictPair:
    """One pair of the conflicts picture.

    Attributes:
        own, intruder: callsigns.
        times: (T,) their common en-route sim times [s].
        probe: (T, 3) the pair's probe coordinates over time: u [m] (distance to go to the
            closest approach), w [m] (signed miss distance), c [m/s] (closing speed).
        distance: (T,) horizontal distance [m].
        closest: index of the closest approach (smallest ``distance``).
        reference: index of the moment the panel's slice is taken at: the pair's first
            resolution advisory, else its first advisory of its highest probability, else its
            first common state.
        probability: highest advised collision probability (NaN without advisories).
    """

    own: str
    intruder: str
    times: np.ndarray
    probe: np.ndarray
    distance: np.ndarray
    closest: int
    reference: int
    probability: float

    @property
    def miss_distance(self) -> float:
        return float(self.distance[self.closest])

    @property
    def closing_speed(self) -> float:
        """c [m/s] at the reference moment."""
        return float(self.probe[self.reference, 2])

    @property
    def reference_time(self) -> float:
        return float(self.times[self.reference])


def _pair_track(tracks: Tracks, own: str, intruder: str) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(times (T,), probe coordinates (T, 3), distance (T,)) of a pair at its common en-route times."""
    from atm_reach.models.probe import probe_coordinates, velocity

    if own not in tracks.times or intruder not in tracks.times:
        return None
    t_own, s_own = tracks.en_route(own)
    t_int, s_int = tracks.en_route(intruder)
    common, i_own, i_int = np.intersect1d(t_own, t_int, return_indices=True)
    if common.size == 0:
        return None
    relative = s_int[i_int, :2] - s_own[i_own, :2]
    closing = velocity(s_int[i_int, 3], s_int[i_int, 5]) - velocity(s_own[i_own, 3], s_own[i_own, 5])
    return common, probe_coordinates(relative, closing), np.hypot(relative[:, 0], relative[:, 1])


def conflict_pairs(recording: Recording, tracks: Tracks) -> list[ConflictPair]:
    """The pairs to draw, most dangerous first (module docstring)."""
    candidates: dict[frozenset, tuple[str, str, float, float]] = {}
    resolution: dict[frozenset, float] = {}          # pair -> stamp of its first resolution advisory
    for _, message in recording.messages("/conflict_advisories"):
        stamp = _seconds(message.header.stamp)
        for advisory in message.advisories:
            if advisory.status != 0 or not math.isfinite(advisory.collision_probability):
                continue
            key = frozenset((advisory.ownship, advisory.intruder))
            if key not in candidates or advisory.collision_probability > candidates[key][2]:
                candidates[key] = (advisory.ownship, advisory.intruder, float(advisory.collision_probability), stamp)
            if getattr(advisory, "alert_level", 0) == RESOLUTION_ADVISORY and key not in resolution:
                resolution[key] = stamp
    pairs = []
    if candidates:
        for own, intruder, probability, peak_stamp in sorted(candidates.values(), key=lambda c: -c[2]):
            stamp = resolution.get(frozenset((own, intruder)), peak_stamp)
            track = _pair_track(tracks, own, intruder)
            if track is not None:
                times, probe, distance = track
                reference = int(np.argmin(np.abs(times - stamp)))
                pairs.append(ConflictPair(own, intruder, times, probe, distance, int(np.argmin(distance)), reference,
                                          probability))
            if len(pairs) == MAX_PAIRS:
                break
        return pairs
    callsigns = sorted(c for c in tracks.times if np.isin(tracks.states[c][:, 4], EN_ROUTE_MODES).any())
    for a_index, own in enumerate(callsigns):
        t_own, s_own = tracks.en_route(own)
        for intruder in callsigns[a_index + 1:]:
            t_int, s_int = tracks.en_route(intruder)
            common, i_own, i_int = np.intersect1d(t_own, t_int, return_indices=True)
            if common.size == 0:
                continue
            distance = np.hypot(*(s_int[i_int, :2] - s_own[i_own, :2]).T)
            close = (distance < CONFLICT_RANGE) & (np.abs(s_int[i_int, 2] - s_own[i_own, 2]) < VERTICAL_SEPARATION)
            if close.any():
                times, probe, distance = _pair_track(tracks, own, intruder)
                pairs.append(ConflictPair(own, intruder, times, probe, distance, int(np.argmin(distance)), 0,
                                          math.nan))
    pairs.sort(key=lambda p: p.miss_distance)
    return pairs[:MAX_PAIRS]


def _load_probe(path: Path | None):
    """The conflict-probe lookup of the table at ``path`` (default ~/.cache/atm_reach/probe.atmr), or None."""
    from atm_reach.models.probe import ProbeLookup
    from atm_reach.tables import TableError, load_table

    path = Path(path).expanduser() if path is not None else DEFAULT_TABLE
    if not path.exists():
        LOG.info("conflicts.png: no conflict-probe table at %s; tracks only", path)
        return None
    try:
        table = load_table(path)
    except TableError as error:
        LOG.info("conflicts.png: conflict-probe table refused (%s); tracks only", error)
        return None
    if [axis.name for axis in table.grid.axes] != ["u", "w", "c"]:
        LOG.info("conflicts.png: %s is a %s table, not a conflict probe; tracks only", path, table.problem)
        return None
    return ProbeLookup.from_table(table)


def _slice_panel(ax, probe, closing_speed: float, radius: float, pairs: list[ConflictPair], colours: list[str],
                 limits: tuple[float, float, float, float] | None):
    """One (u, w) panel: the probe's slice at ``closing_speed`` (if a table), Rc, and the tracks of ``pairs``.

    Returns the colour mesh (None without a table)."""
    mesh = None
    if probe is not None:
        u_nodes, w_nodes = probe.grid.axes[0].points, probe.grid.axes[1].points
        # Up to a little beyond the farthest pass the look-ahead sees at this closing speed.
        u_nodes = u_nodes[u_nodes <= closing_speed * probe.parameters.horizon + radius + 10 * KM]
        uu, ww = np.meshgrid(u_nodes, w_nodes, indexing="ij")
        values = probe.probability(np.stack([uu, ww, np.full_like(uu, closing_speed)], axis=-1))
        mesh = ax.pcolormesh(u_nodes / KM, w_nodes / KM, values.T, shading="nearest", cmap="magma_r", vmin=0.0,
                             vmax=1.0)
        limits = (u_nodes[0] / KM, u_nodes[-1] / KM, w_nodes[0] / KM, w_nodes[-1] / KM)
    circle = np.linspace(0.0, 2 * math.pi, 181)
    ax.plot(radius / KM * np.cos(circle), radius / KM * np.sin(circle), color="tab:cyan", lw=1.5,
            label=f"protected radius Rc = {radius / KM:.2f} km (u^2 + w^2 < Rc^2)")
    for pair, colour in zip(pairs, colours):
        u, w = pair.probe[:, 0] / KM, pair.probe[:, 1] / KM
        inside = (u >= limits[0]) & (u <= limits[1]) & (w >= limits[2]) & (w <= limits[3])
        u, w = np.where(inside, u, np.nan), np.where(inside, w, np.nan)
        ax.plot(u, w, ":", color=colour, lw=0.8)                       # every step, jumps included
        steady = np.concatenate([[True], np.hypot(np.diff(u), np.diff(w)) * KM <= JUMP])
        ax.plot(np.where(steady, u, np.nan), np.where(steady, w, np.nan), color=colour, lw=1.8)
        first = np.flatnonzero(np.isfinite(u))
        if first.size:
            ax.plot(u[first[0]], w[first[0]], marker="o", color=colour, markersize=5)
        ax.plot(pair.probe[pair.reference, 0] / KM, pair.probe[pair.reference, 1] / KM, marker="s", mfc="white",
                mec=colour, markersize=7, mew=1.5)
        ax.plot(pair.probe[pair.closest, 0] / KM, pair.probe[pair.closest, 1] / KM, marker="x", color=colour,
                markersize=9, mew=2)
    ax.set(xlim=limits[:2], ylim=limits[2:], xlabel="u: distance to go to the closest approach [km]",
           ylabel="w: signed miss distance [km]")
    if closing_speed > 0:
        seconds_per_metre = 1.0 / closing_speed
        top = ax.secondary_xaxis("top", functions=(lambda u: u * KM * seconds_per_metre / MINUTE,
                                                    lambda t: t * MINUTE / seconds_per_metre / KM))
        top.set_xlabel("time to closest approach at c [min]", fontsize=8)
    return mesh


def render_conflicts(recording: Recording, tracks: Tracks, path: Path, table_path: Path | None = None,
                     closing_speed: float | None = None) -> Path | None:
    """Write ``conflicts.png`` (module docstring); None when there is nothing to draw.

    Args:
        closing_speed: c of every panel's slice [m/s]; None = each pair's at its reference moment.
    """
    if not tracks.times:
        LOG.info("conflicts.png skipped: no /aircraft_states in the recording")
        return None
    pairs = conflict_pairs(recording, tracks)
    probe = _load_probe(table_path)
    if not pairs and probe is None:
        LOG.info("conflicts.png skipped: no conflict pairs and no conflict-probe table")
        return None
    radius = probe.parameters.protected_radius if probe is not None else 5.0 * KM
    top_speed = probe.grid.axes[2].hi if probe is not None else math.inf
    default_speed = float(np.mean(probe.parameters.speed_range)) * math.sqrt(2.0) if probe is not None \
        else 0.0                                                     # a right-angle crossing of two mean speeds
    panels = [[pair] for pair in pairs] or [[]]
    speeds = [float(np.clip(closing_speed if closing_speed is not None else
                            (panel[0].closing_speed if panel else default_speed), 0.0, top_speed)) for panel in panels]
    columns = min(2, len(panels))
    rows = math.ceil(len(panels) / columns)
    fig = _figure(7.2 * columns + 1.0, 3.7 * rows + 0.9)
    axes = np.atleast_1d(fig.subplots(rows, columns, squeeze=False).ravel())
    colours = ["tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:olive"]
    limits = None
    if probe is None:
        finite = [p.probe[np.isfinite(p.probe[:, 0])] for p in pairs]
        u_high = max(30.0, max(float(np.max(f[:, 0])) / KM for f in finite if f.size) + 5.0)
        w_high = max(15.0, max(float(np.max(np.abs(f[:, 1]))) / KM for f in finite if f.size) + 5.0)
        limits = (-15.0, u_high, -w_high, w_high)
    mesh = None
    for index, (ax, panel, speed) in enumerate(zip(axes, panels, speeds)):
        drawn = _slice_panel(ax, probe, speed, radius, panel, colours[index:index + 1], limits)
        mesh = drawn if drawn is not None else mesh
        if panel:
            pair = panel[0]
            ax.set_title(f"{pair.intruder} from {pair.own}: c = {speed / KNOT:.0f} kt at "
                         f"{_clock(pair.reference_time)}, closest {pair.miss_distance / KM:.1f} km"
                         + (f", peak p {pair.probability:.2f}" if math.isfinite(pair.probability) else ""),
                         fontsize=9)
        else:
            ax.set_title(f"c = {speed / KNOT:.0f} kt (no conflict pairs in the recording)", fontsize=9)
    for ax in axes[len(panels):]:
        ax.axis("off")
    axes[0].plot([], [], "o", color="grey", label="track start")
    axes[0].plot([], [], "s", mfc="white", mec="grey", label="slice taken here (first resolution advisory)")
    axes[0].plot([], [], "x", color="grey", mew=2, label="closest approach")
    axes[0].plot([], [], ":", color="grey", label="jump (a vector or a waypoint changes c)")
    axes[0].legend(loc="upper right", fontsize=6.5, framealpha=0.85)
    if mesh is not None:
        fig.colorbar(mesh, ax=list(axes[:len(panels)]), label=f"collision probability within "
                     f"{probe.parameters.horizon / MINUTE:.0f} min (both keep their velocities)")
    fig.suptitle("Conflict-probe slices over (u, w) at each pair's closing speed, with its track" if probe is not None
                 else "Conflict pairs' tracks in (u, w) (no conflict-probe table)")
    fig.savefig(path, dpi=DPI)
    shown = ", ".join(f"{s / KNOT:.0f}" for s in speeds)
    LOG.info("wrote %s (%d pairs, slice%s at c = %s kt%s)", path, len(pairs), "s" if len(speeds) > 1 else "", shown,
             "" if probe is not None else ", no table")
    return path


# --------------------------------------------------------------------------- trajectory
def ellipse_outline(center: np.ndarray, shape_matrix: np.ndarray, margin: float = 0.0,
                    samples: int = 120) -> np.ndarray:
    """Boundary of {x : (x - c)^T M (x - c) <= 1}, grown by ``margin`` (Minkowski sum with a disc).

    Args:
        center: (2,) [m]; shape_matrix: (2, 2) symmetric positive definite [1/m^2]; margin: [m].

    Returns:
        (samples, 2) boundary points [m].
    """
    eigenvalues, vectors = np.linalg.eigh(shape_matrix)
    semi_axes = 1.0 / np.sqrt(eigenvalues)
    angle = np.linspace(0.0, 2 * math.pi, samples)
    local = np.stack([semi_axes[0] * np.cos(angle), semi_axes[1] * np.sin(angle)], axis=1)
    offset = local @ vectors.T
    if margin > 0:
        # The outward normal of the ellipse at x is M (x - c): convex, so offsetting along it is exact.
        normal = offset @ shape_matrix.T
        offset = offset + margin * normal / np.linalg.norm(normal, axis=1, keepdims=True)
    return center[None, :] + offset


def _cells(snapshot: Any) -> list[tuple[np.ndarray, np.ndarray, float, int]]:
    """(centre (2,) [m], M (2, 2) [1/m^2], protected radius [m], id) of a WeatherSnapshot's cells."""
    return [(np.array([cell.center.x, cell.center.y]), np.asarray(cell.shape_matrix, dtype=float).reshape(2, 2),
             float(cell.protected_radius), int(cell.id)) for cell in snapshot.cells]


def _draw_snapshot(ax, snapshot: Any, colour: str, alpha: float, style: str = "-", label: str | None = None,
                   ring: bool = True) -> list[np.ndarray]:
    drawn = []
    for center, shape, radius, _ in _cells(snapshot):
        outline = ellipse_outline(center, shape) / KM
        ax.fill(outline[:, 0], outline[:, 1], color=colour, alpha=0.18 * alpha, lw=0)
        ax.plot(outline[:, 0], outline[:, 1], style, color=colour, alpha=alpha, lw=1.4, label=label)
        label = None
        drawn.append(outline)
        if ring and radius > 0:
            grown = ellipse_outline(center, shape, radius) / KM
            ax.plot(grown[:, 0], grown[:, 1], ":", color=colour, alpha=alpha, lw=1.0)
            drawn.append(grown)
    return drawn


def _lead(forecast: Any) -> float:
    """Lead time of a forecast's last snapshot [min]."""
    if not forecast.snapshots:
        return 0.0
    return (_seconds(forecast.snapshots[-1].valid_time) - _seconds(forecast.header.stamp)) / MINUTE


def _latest_before(messages: list[tuple[float, Any]], stamp: float, key=None) -> Any | None:
    """The last message whose header stamp is <= ``stamp`` (the first one when all are later)."""
    if not messages:
        return None
    chosen = messages[0][1]
    for _, message in messages:
        if (key(message) if key else _seconds(message.header.stamp)) <= stamp + 1e-6:
            chosen = message
    return chosen


def render_trajectory(recording: Recording, tracks: Tracks, path: Path) -> Path | None:
    """Write ``trajectory.png`` (module docstring); None when there is nothing to draw."""
    published = recording.messages("/trajectory/plan")
    plans = [m for _, m in published if len(m.positions) >= 2]
    if published and not plans:
        last = published[-1][1]
        LOG.info("trajectory.png: %d plans on /trajectory/plan, none with positions (the last: status %d, %s)",
                 len(published), last.status, last.status_message or "no message")
    forecasts = recording.messages("/weather/forecast")
    truths = recording.messages("/weather/truth")
    if not plans and not forecasts and not truths:
        LOG.info("trajectory.png skipped: no planned trajectory and no weather in the recording")
        return None
    latest = plans[-1] if plans else None
    start = _seconds(latest.header.stamp) if latest is not None else \
        _seconds((forecasts or truths)[-1][1].header.stamp)
    end = start + float(latest.final_time) if latest is not None else start
    fig = _figure(10.0, 7.5, layout=None)
    ax = fig.subplots()
    outlines: list[np.ndarray] = []
    forecast = None
    if forecasts:
        if latest is not None and latest.forecast_id:
            matching = [m for _, m in forecasts if m.forecast_id == latest.forecast_id]
            forecast = matching[-1] if matching else _latest_before(forecasts, start)
        else:
            forecast = _latest_before(forecasts, start)
        count = max(1, len(forecast.snapshots))
        for k, snapshot in enumerate(forecast.snapshots):
            outlines += _draw_snapshot(
                ax, snapshot, "tab:blue", 1.0 - 0.75 * k / count, ring=k == 0,
                label=(f"forecast {forecast.forecast_id} issued {_clock(_seconds(forecast.header.stamp))}: cells "
                       f"at +0 (protected ring dotted) to +{_lead(forecast):.0f} min, fading") if k == 0 else None)
    if truths:
        for moment, style, name in ((start, "--", "start"), (end, "-.", "end")):
            truth = _latest_before(truths, moment)
            if truth is not None and truth.snapshots:
                outlines += _draw_snapshot(ax, truth.snapshots[0], "tab:red", 0.9, style, ring=False,
                                           label=f"true cells at {_clock(_seconds(truth.header.stamp))} ({name})")
            if end == start:
                break
    points: list[np.ndarray] = list(outlines)
    if plans:
        for plan in plans[:-1]:
            xy = np.array([[p.x, p.y] for p in plan.positions]) / KM
            ax.plot(xy[:, 0], xy[:, 1], color="tab:green", alpha=0.3, lw=1.0)
            points.append(xy)
        xy = np.array([[p.x, p.y] for p in latest.positions]) / KM
        modes = ", ".join(str(int(m)) for m in latest.mode_sequence)
        ax.plot(xy[:, 0], xy[:, 1], color="tab:green", lw=2.5,
                label=f"plan {latest.plan_id} at {_clock(start)}: modes ({modes}), "
                      f"cost {latest.cost:.1f}" + (f" ({len(plans) - 1} earlier plans faded)" if len(plans) > 1 else ""))
        ax.plot(xy[0, 0], xy[0, 1], "o", color="tab:green")
        points.append(xy)
        flown = [latest.callsign] if latest.callsign in tracks.times else []
        if not flown:
            LOG.info("trajectory.png: %s not in /aircraft_states; no flown path", latest.callsign or "<no callsign>")
    else:
        centres = [c for snapshot in (forecast.snapshots[:1] if forecast is not None else [])
                   for c, _, _, _ in _cells(snapshot)]
        if not centres and truths:
            centres = [c for c, _, _, _ in _cells(truths[-1][1].snapshots[0])] if truths[-1][1].snapshots else []
        flown = []
        for callsign in sorted(tracks.times):
            _, states = tracks.en_route(callsign)
            if states.size and centres and min(np.min(np.hypot(*(states[:, :2] - c).T)) for c in centres) \
                    < WEATHER_NEIGHBOURHOOD:
                flown.append(callsign)
    for callsign in flown:
        _, states = tracks.en_route(callsign)
        if not states.size:
            continue
        xy = states[:, :2] / KM
        ax.plot(xy[:, 0], xy[:, 1], color="black", lw=1.3, label=f"{callsign} flown")
        ax.annotate(callsign, xy[-1], fontsize=8, xytext=(3, 3), textcoords="offset points")
        points.append(xy)
    everything = np.concatenate(points) if points else np.zeros((1, 2))
    low, high = everything.min(axis=0), everything.max(axis=0)
    pad = 0.08 * max(float(np.max(high - low)), 20.0)
    low, high = low - pad, high + pad
    # A figure of the data's shape: km on both axes at one scale without wide empty bands.
    aspect = float(np.clip((high[1] - low[1]) / (high[0] - low[0]), 0.3, 1.5))
    fig.set_size_inches(10.0, max(4.0, 8.8 * aspect + 1.4))
    fig.set_layout_engine("constrained")
    ax.set(xlim=(low[0], high[0]), ylim=(low[1], high[1]), aspect="equal", xlabel="east [km]", ylabel="north [km]",
           title=(f"{latest.callsign}: planned and flown trajectory around the storm cells" if latest is not None
                  else "Storm cells and nearby en-route aircraft (no planned trajectory in the recording)"))
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=7, framealpha=0.85)
    fig.savefig(path, dpi=DPI)
    LOG.info("wrote %s (%d plans, %d flown paths)", path, len(plans), len(flown))
    return path


# --------------------------------------------------------------------------- runway
def switch_costs(schedule: Any, scenario: Path | None, seed: int) -> tuple[np.ndarray, np.ndarray] | str:
    """J(t_s) over the schedule's switch window: (switch times [s], costs [s]) or why it cannot be had.

    The static Stage 2 (thesis section 5.3, ``atm_runway.sweep_switch_times``) on the
    scenario's flight plans, the schedule's current and next configurations and its
    window on a 1-minute grid, with the runway manager's default Stage-2 settings.
    """
    from atm_runway import ArrivalControlSettings, Stage2Settings, sweep_switch_times
    from atm_common.scenario import ScenarioError, default_scenario_path, load_scenario

    if not schedule.next_configuration:
        return "no runway switch planned"
    window = (_seconds(schedule.switch_window_start), _seconds(schedule.switch_window_end))
    if not window[1] > 0:
        return "the schedule has no switch window"
    try:
        loaded = load_scenario(scenario or default_scenario_path(), seed=seed)
    except ScenarioError as error:
        return f"scenario unusable: {error}"
    if loaded.arrivals is None:
        return "the scenario has no arrivals"
    planned = {a.callsign for a in schedule.arrivals}
    flight_plans = {a.callsign for a in loaded.arrivals.aircraft}
    if not planned <= flight_plans:
        return (f"scenario '{loaded.name}' (seed {seed}) does not hold the schedule's arrivals "
                f"(e.g. {sorted(planned - flight_plans)[0]}); give the run's scenario and seed")
    grid = np.arange(math.ceil(window[0] / MINUTE) * MINUTE, window[1] + 1e-6, MINUTE)
    if grid.size == 0:
        grid = np.array([_seconds(schedule.switch_time)])
    settings = Stage2Settings(control=ArrivalControlSettings(holding_time=loaded.arrivals.holding_time))
    try:
        sweep = sweep_switch_times(loaded.arrivals.graph, loaded.arrivals.aircraft,
                                   tuple(schedule.current_configuration), tuple(schedule.next_configuration), grid,
                                   settings, reuse_equal_partitions=True)
    except (ValueError, KeyError) as error:
        return f"Stage 2 failed: {error}"
    return sweep.switch_times, sweep.costs


def render_runway(recording: Recording, path: Path, scenario: Path | None = None, seed: int = 0) -> Path | None:
    """Write ``runway.png`` (module docstring); None when there is nothing to draw."""
    from matplotlib.lines import Line2D

    schedules = [m for _, m in recording.messages("/runway/schedule") if m.arrivals]
    if not schedules:
        LOG.info("runway.png skipped: no /runway/schedule with arrivals in the recording")
        return None
    usable = [m for m in schedules if not m.stale and m.status == 0]
    schedule = (usable or schedules)[-1]
    switching = [m for m in (usable or schedules) if m.next_configuration]

    arrivals = sorted(schedule.arrivals, key=lambda a: (_seconds(a.landing_time), a.callsign))
    rows_height = min(10.5, max(5.0, 0.12 * len(arrivals)))    # a readable line per aircraft
    fig = _figure(11.0, rows_height + 3.2)
    ax_schedule, ax_cost = fig.subplots(2, 1, height_ratios=[rows_height, 3.0])
    runways = sorted({a.runway for a in arrivals})
    colours = {runway: f"C{k}" for k, runway in enumerate(runways)}
    for row, arrival in enumerate(arrivals):
        nominal, landing = _seconds(arrival.nominal_landing_time), _seconds(arrival.landing_time)
        colour = colours[arrival.runway]
        ax_schedule.plot([nominal, landing], [row, row], color=colour, lw=1.0, alpha=0.7)
        ax_schedule.plot(nominal, row, "o", mfc="white", mec=colour, markersize=5)
        ax_schedule.plot(landing, row, "s" if arrival.frozen else "o", color=colour, markersize=5)
        holds = int(sum(arrival.holds))
        if holds:
            ax_schedule.annotate(f"{holds} hold{'s' if holds > 1 else ''}", (landing, row), fontsize=6,
                                 xytext=(4, -2), textcoords="offset points")
    if schedule.next_configuration:
        start, end = _seconds(schedule.switch_window_start), _seconds(schedule.switch_window_end)
        if end > start:
            ax_schedule.axvspan(start, end, color="tab:orange", alpha=0.08)
        ax_schedule.axvline(_seconds(schedule.switch_time), color="tab:orange", lw=1.5)
    ax_schedule.set_yticks(range(len(arrivals)), [a.callsign for a in arrivals], fontsize=6 if len(arrivals) > 40
                           else 7)
    ax_schedule.set_ylim(-0.8, len(arrivals) - 0.2)
    times = [_seconds(a.landing_time) for a in arrivals] + [_seconds(a.nominal_landing_time) for a in arrivals]
    _clock_axis(ax_schedule.xaxis, min(times), max(times))
    configuration = "/".join(schedule.current_configuration)
    switch = (f", switch to {'/'.join(schedule.next_configuration)} at {_clock(_seconds(schedule.switch_time))}"
              if schedule.next_configuration else "")
    ax_schedule.set(xlabel="sim time (landing)", ylabel="aircraft (by planned landing)",
                    title=f"Schedule {schedule.schedule_id} at {_clock(_seconds(schedule.header.stamp))}: "
                          f"{configuration}{switch}; total delay {schedule.total_delay / MINUTE:.1f} min, "
                          f"{schedule.total_holds} holds, cost {schedule.cost / MINUTE:.1f} min"
                          + (" (stale)" if schedule.stale else ""))
    handles = [Line2D([], [], marker="o", mfc="white", mec="grey", ls="none", label="nominal landing"),
               Line2D([], [], marker="o", color="grey", ls="none", label="planned landing"),
               Line2D([], [], marker="s", color="grey", ls="none", label="planned, frozen")]
    handles += [Line2D([], [], color=colours[r], lw=3, label=f"runway {r}") for r in runways]
    if schedule.next_configuration:
        handles.append(Line2D([], [], color="tab:orange", lw=1.5, label="switch time (window shaded)"))
    ax_schedule.legend(handles=handles, loc="upper left", fontsize=7)
    ax_schedule.grid(axis="x", alpha=0.3)

    source = switching[-1] if switching else schedule
    costs = switch_costs(source, scenario, seed)
    if isinstance(costs, str):
        LOG.info("runway.png: J(t_s) left out: %s", costs)
        ax_cost.axis("off")
        ax_cost.text(0.5, 0.5, f"J(t_s) not drawn: {costs}.\natm_msgs/RunwaySchedule carries the chosen switch time "
                     "only;\nthe candidate switch times and their costs would need two float64[] fields.",
                     ha="center", va="center", fontsize=9, transform=ax_cost.transAxes)
    else:
        times, values = costs
        finite = np.isfinite(values)
        ax_cost.plot(times[finite], values[finite] / MINUTE, "o-", color="tab:purple", markersize=3,
                     label="J(t_s), static Stage 2 on the scenario's flight plans")
        if (~finite).any():
            ax_cost.plot(times[~finite], np.full((~finite).sum(), np.nanmin(values[finite]) / MINUTE
                                                 if finite.any() else 0.0), "x", color="tab:red", label="infeasible")
        if finite.any():
            best = int(np.argmin(np.where(finite, values, np.inf)))
            ax_cost.plot(times[best], values[best] / MINUTE, "*", color="tab:purple", markersize=12,
                         label=f"t_s* = {_clock(times[best])}")
        ax_cost.axvline(_seconds(source.switch_time), color="tab:orange", lw=1.5,
                        label=f"runway manager's switch time (schedule {source.schedule_id})")
        _clock_axis(ax_cost.xaxis, float(times[0]), float(times[-1]))
        ax_cost.set(xlabel="switch time t_s", ylabel="J(t_s) [min]",
                    title=f"Cost of the switch time, {'/'.join(source.current_configuration)} -> "
                          f"{'/'.join(source.next_configuration)}")
        ax_cost.grid(alpha=0.3)
        ax_cost.legend(fontsize=7)
    fig.savefig(path, dpi=DPI)
    LOG.info("wrote %s (schedule %d, %d arrivals)", path, schedule.schedule_id, len(arrivals))
    return path


# --------------------------------------------------------------------------- entry points
def render(bag: Path, out_dir: Path, conflict_table: Path | None = None, scenario: Path | None = None,
           seed: int = 0, closing_speed: float | None = None) -> list[Path]:
    """Write the pictures of a recording into ``out_dir``.

    Args:
        bag: rosbag2 folder or ``.mcap`` file.
        out_dir: folder for the PNGs (created if missing).
        conflict_table: conflict-probe table file; None = ~/.cache/atm_reach/probe.atmr.
        scenario, seed: the run's scenario file (None = the embedded default) and seed, for J(t_s).
        closing_speed: closing speed of the conflict slice [m/s]; None = chosen from the pairs.

    Returns:
        The PNGs written, in the order conflicts, trajectory, runway (skipped ones left out).

    Raises:
        ValueError: the bag cannot be read.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    recording = Recording(Path(bag))
    written: list[Path] = []
    try:
        LOG.info("reading %s: %s", bag, ", ".join(sorted(recording.topics())) or "no messages")
        tracks = Tracks.from_recording(recording)
        for name, draw in (
                ("conflicts.png", lambda p: render_conflicts(recording, tracks, p, conflict_table, closing_speed)),
                ("trajectory.png", lambda p: render_trajectory(recording, tracks, p)),
                ("runway.png", lambda p: render_runway(recording, p, scenario, seed))):
            try:
                result = draw(out_dir / name)
            except Exception as error:  # noqa: BLE001 -- one picture failing must not cost the others
                LOG.error("%s failed: %s: %s", name, type(error).__name__, error)
                continue
            if result is not None:
                written.append(result)
    finally:
        recording.close()
    return written


def main(argv: list[str] | None = None) -> None:
    """Entry point of ``pictures BAG [--out DIR] ...``."""
    parser = argparse.ArgumentParser(prog="pictures", description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, help="rosbag2 folder or .mcap file")
    parser.add_argument("--out", type=Path, help="folder for the PNGs (default: the folder holding the bag)")
    parser.add_argument("--conflict-table", type=Path, help=f"conflict-probe table file (default: {DEFAULT_TABLE})")
    parser.add_argument("--scenario", type=Path, help="the run's scenario YAML, for J(t_s) (default: the embedded one)")
    parser.add_argument("--seed", type=int, default=0, help="the run's seed, for J(t_s) (default 0)")
    parser.add_argument("--closing-speed", type=float, help="closing speed of the conflict slice [kt] (default: "
                                                            "the most dangerous pair's when it was most endangered)")
    arguments = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[pictures] %(message)s", stream=sys.stdout)
    out = arguments.out or arguments.bag.resolve().parent
    try:
        written = render(arguments.bag, out, arguments.conflict_table, arguments.scenario, arguments.seed,
                         None if arguments.closing_speed is None else arguments.closing_speed * KNOT)
    except ValueError as error:
        LOG.error("%s", error)
        sys.exit(2)
    LOG.info("%d pictures in %s", len(written), out.resolve())
    sys.exit(0)


if __name__ == "__main__":
    main()
