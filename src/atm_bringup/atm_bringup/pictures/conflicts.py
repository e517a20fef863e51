"""``conflicts.png``: conflict-probe slices with each conflict pair's track in the probe's
coordinates."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .common import (
    DPI,
    EN_ROUTE_MODES,
    KM,
    KNOT,
    LOG,
    MINUTE,
    Recording,
    Tracks,
    clock,
    figure,
    seconds,
)

DEFAULT_TABLE = Path.home() / ".cache" / "atm_reach" / "probe.atmr"
# [m] en-route pairs closer than this are conflict pairs (without advisories)
CONFLICT_RANGE = 20_000.0
# [m] the reach node's default: pairs further apart vertically are not pairs
VERTICAL_SEPARATION = 300.0
MAX_PAIRS = 6  # pairs drawn besides the conflicts (every conflict is drawn)
RESOLUTION_ADVISORY = 2  # ConflictAdvisory alert level
# [m] a track step longer than this in (u, w) is a jump (a vector, a waypoint)
JUMP = 2_000.0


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
        conflict: the pair was a conflict of the run: a resolution advisory, or a probability
            above the alert threshold (the run summary's ``conflicts``).
    """

    own: str
    intruder: str
    times: np.ndarray
    probe: np.ndarray
    distance: np.ndarray
    closest: int
    reference: int
    probability: float
    conflict: bool = False

    @property
    def key(self) -> str:
        """ "A/B" with the callsigns in sorted order, as the run summary names the pair."""
        return "/".join(sorted((self.own, self.intruder)))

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


def _pair_track(
    tracks: Tracks, own: str, intruder: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(times (T,), probe coordinates (T, 3), distance (T,)) of a pair at its common en-route
    times."""
    from atm_reach.models.probe import probe_coordinates, velocity

    if own not in tracks.times or intruder not in tracks.times:
        return None
    t_own, s_own = tracks.en_route(own)
    t_int, s_int = tracks.en_route(intruder)
    common, i_own, i_int = np.intersect1d(t_own, t_int, return_indices=True)
    if common.size == 0:
        return None
    relative = s_int[i_int, :2] - s_own[i_own, :2]
    closing = velocity(s_int[i_int, 3], s_int[i_int, 5]) - velocity(
        s_own[i_own, 3], s_own[i_own, 5]
    )
    return common, probe_coordinates(relative, closing), np.hypot(relative[:, 0], relative[:, 1])


def conflict_pairs(
    recording: Recording, tracks: Tracks, alert_threshold: float | None = None
) -> list[ConflictPair]:
    """The pairs to draw (module docstring): every conflict, most dangerous first, then other
    advised pairs up to ``MAX_PAIRS`` in all; without advisories, the closest pairs.

    Args:
        alert_threshold: probability above which an advised pair is a conflict; None =
            reach_avoid's default.
    """
    if alert_threshold is None:
        from atm_reach.resolution import ResolutionSettings

        alert_threshold = ResolutionSettings().alert_on
    candidates: dict[frozenset, tuple[str, str, float, float]] = {}
    # pair -> stamp of its first resolution advisory
    resolution: dict[frozenset, float] = {}
    for _, message in recording.messages("/conflict_advisories"):
        stamp = seconds(message.header.stamp)
        for advisory in message.advisories:
            if advisory.status != 0 or not math.isfinite(advisory.collision_probability):
                continue
            key = frozenset((advisory.ownship, advisory.intruder))
            if key not in candidates or advisory.collision_probability > candidates[key][2]:
                candidates[key] = (
                    advisory.ownship,
                    advisory.intruder,
                    float(advisory.collision_probability),
                    stamp,
                )
            if (
                getattr(advisory, "alert_level", 0) == RESOLUTION_ADVISORY
                and key not in resolution
            ):
                resolution[key] = stamp
    pairs: list[ConflictPair] = []
    if candidates:

        def is_conflict(candidate: tuple[str, str, float, float]) -> bool:
            return frozenset(candidate[:2]) in resolution or candidate[2] > alert_threshold

        ranked = sorted(candidates.values(), key=lambda c: (not is_conflict(c), -c[2]))
        for own, intruder, probability, peak_stamp in ranked:
            conflict = is_conflict((own, intruder, probability, peak_stamp))
            if not conflict and len(pairs) >= MAX_PAIRS:
                break
            stamp = resolution.get(frozenset((own, intruder)), peak_stamp)
            track = _pair_track(tracks, own, intruder)
            if track is not None:
                times, probe, distance = track
                reference = int(np.argmin(np.abs(times - stamp)))
                pairs.append(
                    ConflictPair(
                        own,
                        intruder,
                        times,
                        probe,
                        distance,
                        int(np.argmin(distance)),
                        reference,
                        probability,
                        conflict,
                    )
                )
            else:
                LOG.info(
                    "conflicts.png: %s/%s was advised but is not in /aircraft_states en route",
                    own,
                    intruder,
                )
        return pairs
    callsigns = sorted(
        c for c in tracks.times if np.isin(tracks.states[c][:, 4], EN_ROUTE_MODES).any()
    )
    for a_index, own in enumerate(callsigns):
        t_own, s_own = tracks.en_route(own)
        for intruder in callsigns[a_index + 1 :]:
            t_int, s_int = tracks.en_route(intruder)
            common, i_own, i_int = np.intersect1d(t_own, t_int, return_indices=True)
            if common.size == 0:
                continue
            distance = np.hypot(*(s_int[i_int, :2] - s_own[i_own, :2]).T)
            close = (distance < CONFLICT_RANGE) & (
                np.abs(s_int[i_int, 2] - s_own[i_own, 2]) < VERTICAL_SEPARATION
            )
            if close.any():
                track = _pair_track(tracks, own, intruder)
                assert track is not None  # both tracked, with common times
                times, probe, distance = track
                pairs.append(
                    ConflictPair(
                        own,
                        intruder,
                        times,
                        probe,
                        distance,
                        int(np.argmin(distance)),
                        0,
                        math.nan,
                    )
                )
    pairs.sort(key=lambda p: p.miss_distance)
    return pairs[:MAX_PAIRS]


def _load_probe(path: Path | None):
    """The conflict-probe lookup of the table at ``path`` (default ~/.cache/atm_reach/probe.atmr),
    or None."""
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
        LOG.info(
            "conflicts.png: %s is a %s table, not a conflict probe; tracks only",
            path,
            table.problem,
        )
        return None
    return ProbeLookup.from_table(table)


def _slice_panel(
    ax,
    probe,
    closing_speed: float,
    radius: float,
    pairs: list[ConflictPair],
    colours: list[str],
    limits: tuple[float, float, float, float] | None,
):
    """One (u, w) panel: the probe's slice at ``closing_speed`` (if a table), Rc, and the tracks of
    ``pairs``.

    Returns the colour mesh (None without a table)."""
    mesh = None
    if probe is not None:
        u_nodes, w_nodes = probe.grid.axes[0].points, probe.grid.axes[1].points
        # Up to a little beyond the farthest pass the look-ahead sees at this closing speed.
        u_nodes = u_nodes[u_nodes <= closing_speed * probe.parameters.horizon + radius + 10 * KM]
        uu, ww = np.meshgrid(u_nodes, w_nodes, indexing="ij")
        values = probe.probability(np.stack([uu, ww, np.full_like(uu, closing_speed)], axis=-1))
        mesh = ax.pcolormesh(
            u_nodes / KM,
            w_nodes / KM,
            values.T,
            shading="nearest",
            cmap="magma_r",
            vmin=0.0,
            vmax=1.0,
        )
        limits = (u_nodes[0] / KM, u_nodes[-1] / KM, w_nodes[0] / KM, w_nodes[-1] / KM)
    assert limits is not None  # the caller gives them when there is no table
    circle = np.linspace(0.0, 2 * math.pi, 181)
    ax.plot(
        radius / KM * np.cos(circle),
        radius / KM * np.sin(circle),
        color="tab:cyan",
        lw=1.5,
        label=f"protected radius Rc = {radius / KM:.2f} km (u^2 + w^2 < Rc^2)",
    )
    for pair, colour in zip(pairs, colours):
        u, w = pair.probe[:, 0] / KM, pair.probe[:, 1] / KM
        inside = (u >= limits[0]) & (u <= limits[1]) & (w >= limits[2]) & (w <= limits[3])
        u, w = np.where(inside, u, np.nan), np.where(inside, w, np.nan)
        ax.plot(u, w, ":", color=colour, lw=0.8)  # every step, jumps included
        steady = np.concatenate([[True], np.hypot(np.diff(u), np.diff(w)) * KM <= JUMP])
        ax.plot(np.where(steady, u, np.nan), np.where(steady, w, np.nan), color=colour, lw=1.8)
        first = np.flatnonzero(np.isfinite(u))
        if first.size:
            ax.plot(u[first[0]], w[first[0]], marker="o", color=colour, markersize=5)
        ax.plot(
            pair.probe[pair.reference, 0] / KM,
            pair.probe[pair.reference, 1] / KM,
            marker="s",
            mfc="white",
            mec=colour,
            markersize=7,
            mew=1.5,
        )
        ax.plot(
            pair.probe[pair.closest, 0] / KM,
            pair.probe[pair.closest, 1] / KM,
            marker="x",
            color=colour,
            markersize=9,
            mew=2,
        )
    ax.set(
        xlim=limits[:2],
        ylim=limits[2:],
        xlabel="u: distance to go to the closest approach [km]",
        ylabel="w: signed miss distance [km]",
    )
    if closing_speed > 0:
        seconds_per_metre = 1.0 / closing_speed
        top = ax.secondary_xaxis(
            "top",
            functions=(
                lambda u: u * KM * seconds_per_metre / MINUTE,
                lambda t: t * MINUTE / seconds_per_metre / KM,
            ),
        )
        top.set_xlabel("time to closest approach at c [min]", fontsize=8)
    return mesh


@dataclass(frozen=True)
class ConflictsDrawing:
    """What ``conflicts.png`` shows.

    Attributes:
        path: the PNG.
        pairs: the pairs drawn, one panel each, in panel order.
        closing_speeds: c of each panel's slice [m/s].
        table: the probe table drawn under the tracks (None: tracks only).
    """

    path: Path
    pairs: tuple[ConflictPair, ...]
    closing_speeds: tuple[float, ...]
    table: Path | None


def render_conflicts(
    recording: Recording,
    tracks: Tracks,
    path: Path,
    table_path: Path | None = None,
    closing_speed: float | None = None,
    alert_threshold: float | None = None,
) -> ConflictsDrawing | None:
    """Write ``conflicts.png`` (package docstring); None when there is nothing to draw.

    Args:
        closing_speed: c of every panel's slice [m/s]; None = each pair's at its reference moment.
        alert_threshold: see :func:`conflict_pairs`.
    """
    if not tracks.times:
        LOG.info("conflicts.png skipped: no /aircraft_states in the recording")
        return None
    pairs = conflict_pairs(recording, tracks, alert_threshold)
    probe_path = Path(table_path).expanduser() if table_path is not None else DEFAULT_TABLE
    probe = _load_probe(probe_path)
    if not pairs and probe is None:
        LOG.info("conflicts.png skipped: no conflict pairs and no conflict-probe table")
        return None
    radius = probe.parameters.protected_radius if probe is not None else 5.0 * KM
    top_speed = probe.grid.axes[2].hi if probe is not None else math.inf
    default_speed = (
        float(np.mean(probe.parameters.speed_range)) * math.sqrt(2.0) if probe is not None else 0.0
    )  # a right-angle crossing of two mean speeds
    panels = [[pair] for pair in pairs] or [[]]
    speeds = [
        float(
            np.clip(
                closing_speed
                if closing_speed is not None
                else (panel[0].closing_speed if panel else default_speed),
                0.0,
                top_speed,
            )
        )
        for panel in panels
    ]
    columns = min(2, len(panels))
    rows = math.ceil(len(panels) / columns)
    # many conflicts: smaller panels, all drawn
    row_height = 3.7 if rows <= 3 else max(2.4, 11.5 / rows)
    fig = figure(7.2 * columns + 1.0, row_height * rows + 0.9)
    axes = np.atleast_1d(fig.subplots(rows, columns, squeeze=False).ravel())
    colours = [f"C{k % 10}" for k in range(len(panels))]
    limits = None
    if probe is None:
        finite = [p.probe[np.isfinite(p.probe[:, 0])] for p in pairs]
        u_high = max(30.0, max(float(np.max(f[:, 0])) / KM for f in finite if f.size) + 5.0)
        w_high = max(
            15.0, max(float(np.max(np.abs(f[:, 1]))) / KM for f in finite if f.size) + 5.0
        )
        limits = (-15.0, u_high, -w_high, w_high)
    mesh = None
    for index, (ax, panel, speed) in enumerate(zip(axes, panels, speeds)):
        drawn = _slice_panel(ax, probe, speed, radius, panel, colours[index : index + 1], limits)
        mesh = drawn if drawn is not None else mesh
        if panel:
            pair = panel[0]
            ax.set_title(
                ("conflict " if pair.conflict else "advised ")
                + f"{pair.intruder} from {pair.own}: c = {speed / KNOT:.0f} kt at "
                f"{clock(pair.reference_time)}, closest {pair.miss_distance / KM:.1f} km"
                + (f", peak p {pair.probability:.2f}" if math.isfinite(pair.probability) else ""),
                fontsize=9,
            )
        else:
            ax.set_title(
                f"c = {speed / KNOT:.0f} kt (no conflict pairs in the recording)", fontsize=9
            )
    for ax in axes[len(panels) :]:
        ax.axis("off")
    axes[0].plot([], [], "o", color="grey", label="track start")
    axes[0].plot(
        [], [], "s", mfc="white", mec="grey", label="slice taken here (first resolution advisory)"
    )
    axes[0].plot([], [], "x", color="grey", mew=2, label="closest approach")
    axes[0].plot([], [], ":", color="grey", label="jump (a vector or a waypoint changes c)")
    axes[0].legend(loc="upper right", fontsize=6.5, framealpha=0.85)
    if mesh is not None:
        fig.colorbar(
            mesh,
            ax=list(axes[: len(panels)]),
            label=f"collision probability within "
            f"{probe.parameters.horizon / MINUTE:.0f} min (both keep their velocities)",
        )
    fig.suptitle(
        "Conflict-probe slices over (u, w) at each pair's closing speed, with its track"
        if probe is not None
        else "Conflict pairs' tracks in (u, w) (no conflict-probe table)"
    )
    fig.savefig(path, dpi=DPI)
    shown = ", ".join(f"{s / KNOT:.0f}" for s in speeds)
    LOG.info(
        "wrote %s (%d pairs, slice%s at c = %s kt%s)",
        path,
        len(pairs),
        "s" if len(speeds) > 1 else "",
        shown,
        "" if probe is not None else ", no table",
    )
    return ConflictsDrawing(
        path, tuple(pairs), tuple(speeds), probe_path if probe is not None else None
    )
