"""``traffic.png``: the recorded tracks of a run in the map frame, georeferenced by its origin.

Every aircraft of ``/aircraft_states`` is drawn as its track over the run (x east, y north
[km] in the map frame), the pairs reach_avoid advised on ``/conflict_advisories`` in colour
with their callsigns, the others in grey. When the bag holds ``/frame_origin``
(sensor_msgs/NavSatFix, the surveillance replay's latched origin), parallels and meridians
are drawn through the map with :class:`atm_common.geodesy.LocalTangentPlane`, so the picture
reads in latitude and longitude too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .common import DPI, KM, LOG, Recording, Tracks, clock, figure

MAX_LABELLED = 8  # advised pairs drawn in colour with their callsigns


@dataclass(frozen=True)
class TrafficDrawing:
    """What ``traffic.png`` shows.

    Attributes:
        path: the PNG.
        aircraft: callsigns drawn.
        advised: advised pairs drawn in colour, most probable first ("A/B").
        origin: (latitude deg, longitude deg, height m) of the frame, None without /frame_origin.
        start, end: the first and last states' times [s].
    """

    path: Path
    aircraft: tuple[str, ...]
    advised: tuple[str, ...]
    origin: tuple[float, float, float] | None
    start: float
    end: float


def _advised_pairs(recording: Recording) -> list[tuple[str, str, float]]:
    """(own, intruder, highest probability) of every pair advised, most probable first."""
    best: dict[frozenset, tuple[str, str, float]] = {}
    for _, message in recording.messages("/conflict_advisories"):
        for advisory in message.advisories:
            probability = float(advisory.collision_probability)
            if advisory.status != 0 or not math.isfinite(probability):
                continue
            key = frozenset((advisory.ownship, advisory.intruder))
            if key not in best or probability > best[key][2]:
                best[key] = (advisory.ownship, advisory.intruder, probability)
    return sorted(best.values(), key=lambda pair: -pair[2])


def _graticule(ax, origin: tuple[float, float, float], limits: tuple[float, ...]) -> None:
    """Parallels and meridians at a round step across the axes' limits [km], each labelled where
    it enters the axes (parallels on the left, meridians at the bottom)."""
    from atm_common.geodesy import LocalTangentPlane

    frame = LocalTangentPlane(*origin)
    x0, x1, y0, y1 = (v * KM for v in limits)
    corners_lat, corners_lon, _ = frame.map_to_geodetic(
        np.array([x0, x1, x0, x1]), np.array([y0, y0, y1, y1]), np.zeros(4)
    )
    span = max(np.ptp(corners_lat), np.ptp(corners_lon))
    step = next((s for s in (0.1, 0.25, 0.5, 1.0, 2.0, 5.0) if span / s <= 8), 10.0)
    lat_lo, lat_hi = corners_lat.min() - step, corners_lat.max() + step
    lon_lo, lon_hi = corners_lon.min() - step, corners_lon.max() + step
    fine = np.linspace(0.0, 1.0, 200)

    def draw(lats: np.ndarray, lons: np.ndarray, text: str, parallel: bool) -> None:
        x, y, _ = frame.geodetic_to_map(lats, lons, np.zeros_like(lats))
        x, y = x / KM, y / KM
        ax.plot(x, y, color="0.82", lw=0.6, zorder=0)
        inside = np.flatnonzero(
            (x >= limits[0]) & (x <= limits[1]) & (y >= limits[2]) & (y <= limits[3])
        )
        if inside.size:
            at = inside[np.argmin(x[inside])] if parallel else inside[np.argmin(y[inside])]
            ax.annotate(
                text,
                (x[at], y[at]),
                fontsize=6,
                color="0.45",
                xytext=(2, 2),
                textcoords="offset points",
            )

    for lat in np.arange(math.floor(lat_lo / step) * step, lat_hi, step):
        lons = lon_lo + (lon_hi - lon_lo) * fine
        draw(np.full_like(lons, lat), lons, f"{abs(lat):.2f}°{'N' if lat >= 0 else 'S'}", True)
    for lon in np.arange(math.floor(lon_lo / step) * step, lon_hi, step):
        lats = lat_lo + (lat_hi - lat_lo) * fine
        draw(lats, np.full_like(lats, lon), f"{abs(lon):.2f}°{'E' if lon >= 0 else 'W'}", False)


def render_traffic(bag: Path, path: Path) -> TrafficDrawing | None:
    """Write ``traffic.png`` (module docstring) from a bag; None when it has no aircraft states.

    Raises:
        ValueError: the bag cannot be read.
    """
    recording = Recording(Path(bag))
    try:
        tracks = Tracks.from_recording(recording)
        if not tracks.times:
            LOG.info("traffic.png skipped: no /aircraft_states in the recording")
            return None
        origins = recording.messages("/frame_origin")
        origin = None
        if origins:
            fix = origins[-1][1]
            origin = (float(fix.latitude), float(fix.longitude), float(fix.altitude))
        advised = [
            p for p in _advised_pairs(recording) if p[0] in tracks.times and p[1] in tracks.times
        ]
    finally:
        recording.close()
    start = min(float(t[0]) for t in tracks.times.values())
    end = max(float(t[-1]) for t in tracks.times.values())
    every = np.concatenate([states[:, :2] for states in tracks.states.values()]) / KM
    low, high = every.min(axis=0), every.max(axis=0)
    margin = 0.05 * max(float(np.max(high - low)), 1.0)
    limits = (low[0] - margin, high[0] + margin, low[1] - margin, high[1] + margin)
    height = 9.0 * (limits[3] - limits[2]) / max(limits[1] - limits[0], 1e-9) + 1.0
    fig = figure(9.0, float(np.clip(height, 4.0, 12.0)))
    ax = fig.subplots()
    for states in tracks.states.values():
        ax.plot(states[:, 0] / KM, states[:, 1] / KM, color="0.55", lw=0.6)
    colours = [f"C{k % 10}" for k in range(MAX_LABELLED)]
    labelled = []
    for (own, intruder, probability), colour in zip(advised, colours):
        for callsign in (own, intruder):
            states = tracks.states[callsign]
            ax.plot(states[:, 0] / KM, states[:, 1] / KM, color=colour, lw=1.6)
            ax.plot(states[-1, 0] / KM, states[-1, 1] / KM, "o", color=colour, ms=3)
            ax.annotate(
                callsign, (states[-1, 0] / KM, states[-1, 1] / KM), fontsize=7, color=colour
            )
        ax.plot([], [], color=colour, lw=1.6, label=f"{own}/{intruder}: peak p {probability:.3f}")
        labelled.append("/".join(sorted((own, intruder))))
    if origin is not None:
        _graticule(ax, origin, limits)
    ax.set(xlim=limits[:2], ylim=limits[2:])
    ax.set_aspect("equal", adjustable="box")
    ax.set(xlabel="x east [km] (map frame)", ylabel="y north [km] (map frame)")
    where = (
        f"origin {origin[0]:.4f}°, {origin[1]:.4f}°, {origin[2]:.0f} m"
        if origin is not None
        else "no frame origin in the recording"
    )
    ax.set_title(
        f"Recorded traffic: {len(tracks.times)} aircraft, {clock(start)}-{clock(end)} UTC; "
        f"{len(advised)} pairs advised ({where})",
        fontsize=9,
    )
    if labelled:
        ax.legend(loc="upper right", fontsize=7, framealpha=0.85)
    fig.savefig(path, dpi=DPI)
    LOG.info("wrote %s (%d aircraft, %d advised pairs)", path, len(tracks.times), len(advised))
    return TrafficDrawing(
        Path(path),
        tuple(sorted(tracks.times)),
        tuple(labelled),
        origin,
        start,
        end,
    )
