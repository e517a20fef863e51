"""``trajectory.png``: planned trajectories around the forecast storm cells, the goal and the flown
path."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .common import DPI, KM, LOG, MINUTE, Recording, Tracks, clock, figure, seconds

# [m] aircraft flying closer than this to a cell centre are drawn (no plan)
WEATHER_NEIGHBOURHOOD = 60_000.0
# [s] of flown path drawn before the first plan and after the last one ends
FLOWN_MARGIN = 120.0
# plans named in the legend (the latest ones); earlier ones are counted
PLANS_NAMED = 4


def ellipse_outline(
    center: np.ndarray, shape_matrix: np.ndarray, margin: float = 0.0, samples: int = 120
) -> np.ndarray:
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
        # The outward normal of the ellipse at x is M (x - c): convex, so offsetting along it is
        # exact.
        normal = offset @ shape_matrix.T
        offset = offset + margin * normal / np.linalg.norm(normal, axis=1, keepdims=True)
    return center[None, :] + offset


def _cells(snapshot: Any) -> list[tuple[np.ndarray, np.ndarray, float, int]]:
    """(centre (2,) [m], M (2, 2) [1/m^2], protected radius [m], id) of a WeatherSnapshot's
    cells."""
    return [
        (
            np.array([cell.center.x, cell.center.y]),
            np.asarray(cell.shape_matrix, dtype=float).reshape(2, 2),
            float(cell.protected_radius),
            int(cell.id),
        )
        for cell in snapshot.cells
    ]


def _draw_snapshot(
    ax,
    snapshot: Any,
    colour: str,
    alpha: float,
    style: str = "-",
    label: str | None = None,
    ring: bool = True,
) -> list[np.ndarray]:
    drawn = []
    for center, shape, radius, _ in _cells(snapshot):
        outline = ellipse_outline(center, shape) / KM
        ax.fill(outline[:, 0], outline[:, 1], color=colour, alpha=0.18 * alpha, lw=0)
        ax.plot(
            outline[:, 0], outline[:, 1], style, color=colour, alpha=alpha, lw=1.4, label=label
        )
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
    return (seconds(forecast.snapshots[-1].valid_time) - seconds(forecast.header.stamp)) / MINUTE


def _latest_before(messages: list[tuple[float, Any]], stamp: float, key=None) -> Any | None:
    """The last message whose header stamp is <= ``stamp`` (the first one when all are later)."""
    if not messages:
        return None
    chosen = messages[0][1]
    for _, message in messages:
        if (key(message) if key else seconds(message.header.stamp)) <= stamp + 1e-6:
            chosen = message
    return chosen


@dataclass(frozen=True)
class PlanDrawn:
    """One planned trajectory of ``trajectory.png``.

    Attributes:
        plan_id, callsign: the plan.
        start, end: its start (header stamp) and end (start + final_time) [s].
        forecast_id: the forecast it was made from (the id of its first publication).
        forecast_issued: that forecast's issue time [s]; None when the forecast is not recorded.
        checked_forecast_id: the latest forecast the plan was found clear of (its last
            publication).
    """

    plan_id: int
    callsign: str
    start: float
    end: float
    forecast_id: int
    forecast_issued: float | None
    checked_forecast_id: int


@dataclass(frozen=True)
class RingDrawn:
    """A cell drawn at the moment the latest plan passes closest to it (in the cell's shape
    metric).

    Attributes:
        cell_id: the forecast cell.
        time: when the plan passes it [s].
        center: (2,) the cell's forecast centre then [m].
        clearance: distance from the plan's position then to the cell's protected ring [m]
            (negative inside it).
        shape: (2, 2) the cell's shape matrix M then [1/m^2]; protected_radius: its ring's margin
            [m].
        position: (2,) the plan's position then [m].
    """

    cell_id: int
    time: float
    center: np.ndarray
    clearance: float
    shape: np.ndarray
    protected_radius: float
    position: np.ndarray


@dataclass(frozen=True)
class TrajectoryDrawing:
    """What ``trajectory.png`` shows.

    Attributes:
        path: the PNG.
        plans: the plans drawn, oldest first (the last one bold).
        forecast_id: the forecast whose cells are drawn (the latest plan's; 0 without a plan).
        goal: (east, north) [m] of the latest plan's goal, None when it has none.
        rings: the cells of that forecast at the times the latest plan passes them.
        flown: callsigns whose flown path is drawn; flown_span: its time span [s] (None: none
            drawn).
        frame: (east min, east max, north min, north max) of the axes [km].
    """

    path: Path
    plans: tuple[PlanDrawn, ...]
    forecast_id: int
    goal: tuple[float, float] | None
    rings: tuple[RingDrawn, ...]
    flown: tuple[str, ...]
    flown_span: tuple[float, float] | None
    frame: tuple[float, float, float, float]


def distinct_plans(published: list[tuple[float, Any]]) -> list[tuple[Any, Any]]:
    """(first, last) publication of every plan with positions, by plan id in publication order.

    A plan is published again when a newer forecast leaves it clear (with that forecast's id)
    or when a later request fails (stale); its first publication names the forecast it was made
    from.
    """
    first: dict[int, Any] = {}
    last: dict[int, Any] = {}
    for _, message in published:
        if len(message.positions) < 2 or message.plan_id == 0:
            continue
        first.setdefault(int(message.plan_id), message)
        last[int(message.plan_id)] = message
    return [(first[k], last[k]) for k in first]


def _cell_track(
    forecast: Any, cell_id: int, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A forecast cell at ``times`` (T,) [s]: centres (T, 2) [m], interpolated linearly between the
    snapshots that hold the cell (held constant outside them), and the shape matrices (T, 2, 2) and
    protected radii (T,)
    [m] of the snapshot nearest each time."""
    samples = [
        (seconds(snapshot.valid_time), center, shape, radius)
        for snapshot in forecast.snapshots
        for center, shape, radius, identity in _cells(snapshot)
        if identity == cell_id
    ]
    valid = np.array([s[0] for s in samples])
    centres = np.array([s[1] for s in samples])
    nearest = np.argmin(np.abs(times[:, None] - valid[None, :]), axis=1)
    interpolated = np.stack(
        [np.interp(times, valid, centres[:, 0]), np.interp(times, valid, centres[:, 1])], axis=1
    )
    return (
        interpolated,
        np.array([samples[k][2] for k in nearest]).reshape(-1, 2, 2),
        np.array([samples[k][3] for k in nearest], dtype=float),
    )


def closest_passes(plan: Any, forecast: Any) -> list[RingDrawn]:
    """Each cell of ``forecast`` at the sample time of ``plan`` where the plan is deepest in (or
    least far from) the cell in the cell's own metric sqrt((x - c)^T M (x - c))."""
    start = seconds(plan.header.stamp)
    times = start + np.asarray(plan.sample_times, dtype=float)
    xy = np.array([[p.x, p.y] for p in plan.positions])
    if times.size != len(xy):
        times = np.linspace(start, start + float(plan.final_time), len(xy))
    identities = sorted({int(c.id) for snapshot in forecast.snapshots for c in snapshot.cells})
    rings = []
    for identity in identities:
        centres, shapes, radii = _cell_track(forecast, identity, times)
        offsets = xy - centres
        k = int(np.argmin(np.einsum("ni,nij,nj->n", offsets, shapes, offsets)))
        ring = ellipse_outline(centres[k], shapes[k], radii[k], samples=720)
        distance = float(np.min(np.hypot(*(ring - xy[k]).T)))
        rings.append(
            RingDrawn(
                identity,
                float(times[k]),
                centres[k],
                -distance if _inside(ring, xy[k]) else distance,
                shapes[k],
                float(radii[k]),
                xy[k],
            )
        )
    return rings


def _inside(polygon: np.ndarray, point: np.ndarray) -> bool:
    """Whether ``point`` (2,) lies inside the closed convex ``polygon`` (N, 2) (counter-clockwise
    or not)."""
    edges = np.roll(polygon, -1, axis=0) - polygon
    cross = edges[:, 0] * (point[1] - polygon[:, 1]) - edges[:, 1] * (point[0] - polygon[:, 0])
    return bool(np.all(cross >= 0) or np.all(cross <= 0))


def render_trajectory(
    recording: Recording, tracks: Tracks, path: Path
) -> TrajectoryDrawing | None:
    """Write ``trajectory.png`` (package docstring); None when there is nothing to draw."""
    published = recording.messages("/trajectory/plan")
    forecasts = [m for _, m in recording.messages("/weather/forecast")]
    truths = recording.messages("/weather/truth")
    pairs = distinct_plans(published)
    if pairs:
        callsign = pairs[-1][1].callsign
        pairs = [(first, last) for first, last in pairs if last.callsign == callsign]
    elif published:
        last = published[-1][1]
        LOG.info(
            "trajectory.png: %d plans on /trajectory/plan, none with positions (the last: status "
            "%d, %s)",
            len(published),
            last.status,
            last.status_message or "no message",
        )
    if not pairs and not forecasts and not truths:
        LOG.info("trajectory.png skipped: no planned trajectory and no weather in the recording")
        return None
    by_id = {int(f.forecast_id): f for f in forecasts}
    drawn = [
        PlanDrawn(
            int(first.plan_id),
            last.callsign,
            seconds(first.header.stamp),
            seconds(first.header.stamp) + float(first.final_time),
            int(first.forecast_id),
            seconds(by_id[first.forecast_id].header.stamp) if first.forecast_id in by_id else None,
            int(last.forecast_id),
        )
        for first, last in pairs
    ]
    latest = pairs[-1][1] if pairs else None
    start = (
        drawn[-1].start
        if drawn
        else seconds(((forecasts and forecasts[-1]) or truths[-1][1]).header.stamp)
    )
    end = drawn[-1].end if drawn else start
    fig = figure(10.0, 7.5, layout=None)
    ax = fig.subplots()
    points: list[np.ndarray] = []

    # The forecast the latest plan was made from (without a plan: the latest before now).
    forecast = (
        by_id.get(drawn[-1].forecast_id) if drawn else (forecasts[-1] if forecasts else None)
    )
    if drawn and forecast is None and forecasts:
        LOG.info(
            "trajectory.png: forecast %d of plan %d is not in the recording; no forecast cells "
            "drawn",
            drawn[-1].forecast_id,
            drawn[-1].plan_id,
        )
    if forecast is not None:
        count = max(1, len(forecast.snapshots))
        for k, snapshot in enumerate(forecast.snapshots):
            outlines = _draw_snapshot(
                ax,
                snapshot,
                "tab:blue",
                1.0 - 0.75 * k / count,
                ring=k == 0 and not drawn,
                label=(
                    f"forecast {forecast.forecast_id} issued "
                    f"{clock(seconds(forecast.header.stamp))}: cells "
                    f"+0 to +{_lead(forecast):.0f} min, fading"
                )
                if k == 0
                else None,
            )
            if not drawn:
                points += outlines
    if truths:
        for moment, style, name in ((start, "--", "start"), (end, "-.", "end")):
            truth = _latest_before(truths, moment)
            if truth is not None and truth.snapshots:
                outlines = _draw_snapshot(
                    ax,
                    truth.snapshots[0],
                    "tab:red",
                    0.9,
                    style,
                    ring=False,
                    label=f"true cells at {clock(seconds(truth.header.stamp))} (plan {name})"
                    if drawn
                    else f"true cells at {clock(seconds(truth.header.stamp))}",
                )
                if not drawn:
                    points += outlines
            if end == start:
                break

    rings: list[RingDrawn] = []
    goal = None
    flown: list[str] = []
    flown_span = None
    if drawn:
        assert latest is not None  # drawn has one entry per pair
        named = {plan.plan_id for plan in drawn[-PLANS_NAMED:]}
        for (first, _), plan in zip(pairs, drawn):
            xy = np.array([[p.x, p.y] for p in first.positions]) / KM
            bold = plan is drawn[-1]
            issued = (
                f" issued {clock(plan.forecast_issued)}"
                if plan.forecast_issued is not None
                else ""
            )
            label = (
                (
                    f"plan {plan.plan_id} at {clock(plan.start)} from forecast "
                    f"{plan.forecast_id}{issued}"
                    + (
                        f" (clear of forecast {plan.checked_forecast_id} later)"
                        if plan.checked_forecast_id != plan.forecast_id
                        else ""
                    )
                )
                if plan.plan_id in named
                else None
            )
            if bold:
                assert label is not None  # the latest plan is one of those named
                modes = ", ".join(str(int(m)) for m in latest.mode_sequence)
                label += f": modes ({modes}), cost {latest.cost:.1f}"
            ax.plot(
                xy[:, 0],
                xy[:, 1],
                color="tab:green",
                alpha=1.0 if bold else 0.35,
                lw=2.5 if bold else 1.0,
                label=label,
            )
            ax.plot(xy[0, 0], xy[0, 1], "o", color="tab:green", alpha=1.0 if bold else 0.35)
            points.append(xy)
        if len(drawn) > PLANS_NAMED:
            ax.plot(
                [],
                [],
                color="tab:green",
                alpha=0.35,
                lw=1.0,
                label=f"{len(drawn) - PLANS_NAMED} earlier plans",
            )
        if hasattr(latest, "goal") and all(
            math.isfinite(v) for v in (latest.goal.x, latest.goal.y)
        ):
            goal = (float(latest.goal.x), float(latest.goal.y))
            ax.plot(
                goal[0] / KM,
                goal[1] / KM,
                "*",
                color="tab:green",
                markersize=14,
                mec="black",
                mew=0.6,
                label=f"goal ({goal[0] / KM:.0f}, {goal[1] / KM:.0f}) km",
                ls="none",
            )
            points.append(np.array([goal]) / KM)
        if forecast is not None:
            rings = closest_passes(pairs[-1][0], forecast)
            for index, ring in enumerate(rings):
                cell = ellipse_outline(ring.center, ring.shape) / KM
                grown = ellipse_outline(ring.center, ring.shape, ring.protected_radius) / KM
                ax.fill(cell[:, 0], cell[:, 1], color="tab:purple", alpha=0.15, lw=0)
                ax.plot(
                    grown[:, 0],
                    grown[:, 1],
                    ":",
                    color="tab:purple",
                    lw=1.3,
                    label="protected ring of each cell when the plan passes it"
                    if index == 0
                    else None,
                )
                at = ring.position / KM
                ax.plot(at[0], at[1], "D", color="tab:purple", markersize=4)
                ax.annotate(
                    f"cell {ring.cell_id} {clock(ring.time)}, {ring.clearance / KM:+.1f} km",
                    at,
                    fontsize=7,
                    xytext=(5, -10),
                    textcoords="offset points",
                    color="tab:purple",
                )
                points.append(grown)
        if latest.callsign in tracks.times:
            flown = [latest.callsign]
            flown_span = (drawn[0].start - FLOWN_MARGIN, max(p.end for p in drawn) + FLOWN_MARGIN)
        else:
            LOG.info(
                "trajectory.png: %s not in /aircraft_states; no flown path",
                latest.callsign or "<no callsign>",
            )
    else:
        centres = [
            c
            for snapshot in (forecast.snapshots[:1] if forecast is not None else [])
            for c, _, _, _ in _cells(snapshot)
        ]
        if not centres and truths:
            centres = (
                [c for c, _, _, _ in _cells(truths[-1][1].snapshots[0])]
                if truths[-1][1].snapshots
                else []
            )
        for callsign in sorted(tracks.times):
            _, states = tracks.en_route(callsign)
            if (
                states.size
                and centres
                and min(np.min(np.hypot(*(states[:, :2] - c).T)) for c in centres)
                < WEATHER_NEIGHBOURHOOD
            ):
                flown.append(callsign)
    for callsign in flown:
        times, states = tracks.en_route(callsign)
        if flown_span is not None:
            keep = (times >= flown_span[0]) & (times <= flown_span[1])
            times, states = times[keep], states[keep]
        if not states.size:
            continue
        xy = states[:, :2] / KM
        ax.plot(
            xy[:, 0],
            xy[:, 1],
            color="black",
            lw=1.3,
            label=f"{callsign} flown"
            + (f" {clock(times[0])}-{clock(times[-1])}" if flown_span else ""),
        )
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
    ax.set(
        xlim=(low[0], high[0]),
        ylim=(low[1], high[1]),
        aspect="equal",
        xlabel="east [km]",
        ylabel="north [km]",
        title=(
            f"{latest.callsign}: planned and flown trajectory around the storm cells"
            if latest is not None
            else "Storm cells and nearby en-route aircraft (no planned trajectory in the "
            "recording)"
        ),
    )
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=7, framealpha=0.85)
    fig.savefig(path, dpi=DPI)
    LOG.info("wrote %s (%d plans, %d flown paths)", path, len(drawn), len(flown))
    return TrajectoryDrawing(
        path,
        tuple(drawn),
        int(forecast.forecast_id) if forecast is not None and drawn else 0,
        goal,
        tuple(rings),
        tuple(flown),
        flown_span,
        (float(low[0]), float(high[0]), float(low[1]), float(high[1])),
    )
