"""``runway.png``: the runway manager's schedule, the cost of each candidate switch time, and
the switch time chosen at each re-solve."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .common import DPI, LOG, MINUTE, Recording, clock, clock_axis, figure, seconds

SCHEDULED = (0, 5)  # RunwaySchedule OK and FEASIBLE: a schedule to fly


@dataclass(frozen=True)
class RunwayDrawing:
    """What ``runway.png`` shows.

    Attributes:
        path: the PNG.
        schedule_id: the schedule of the upper panel (the latest feasible one).
        switch_time: the switch time marked in it [s] (None: no switch planned).
        sweep_schedule_id: the schedule whose J(t_s) is drawn: the latest feasible one that
            weighed more than one switch time (0: none did).
        candidate_times, candidate_costs: its candidate switch times [s] and costs [s] (inf:
            infeasible).
        chosen_switch_time: the switch time that schedule chose, starred on its J(t_s) [s].
        resolve_times, resolve_switch_times: every feasible schedule with a switch: when it was
            computed [s] and the switch time it chose [s].
    """

    path: Path
    schedule_id: int
    switch_time: float | None
    sweep_schedule_id: int
    candidate_times: np.ndarray
    candidate_costs: np.ndarray
    chosen_switch_time: float | None
    resolve_times: np.ndarray
    resolve_switch_times: np.ndarray


def _candidates(schedule: Any) -> tuple[np.ndarray, np.ndarray]:
    times = np.array(
        [seconds(t) for t in getattr(schedule, "candidate_switch_times", [])], dtype=float
    )
    costs = np.asarray(getattr(schedule, "candidate_costs", []), dtype=float)
    return (times, costs) if times.size == costs.size else (np.zeros(0), np.zeros(0))


def _draw_schedule(ax, schedule: Any) -> None:
    """Nominal and planned landing of every aircraft, its runway and holds, the switch time and
    window."""
    from matplotlib.lines import Line2D

    arrivals = sorted(schedule.arrivals, key=lambda a: (seconds(a.landing_time), a.callsign))
    runways = sorted({a.runway for a in arrivals})
    colours = {runway: f"C{k}" for k, runway in enumerate(runways)}
    for row, arrival in enumerate(arrivals):
        nominal, landing = seconds(arrival.nominal_landing_time), seconds(arrival.landing_time)
        colour = colours[arrival.runway]
        ax.plot([nominal, landing], [row, row], color=colour, lw=1.0, alpha=0.7)
        ax.plot(nominal, row, "o", mfc="white", mec=colour, markersize=5)
        ax.plot(landing, row, "s" if arrival.frozen else "o", color=colour, markersize=5)
        holds = int(sum(arrival.holds))
        if holds:
            ax.annotate(
                f"{holds} hold{'s' if holds > 1 else ''}",
                (landing, row),
                fontsize=6,
                xytext=(4, -2),
                textcoords="offset points",
            )
    if schedule.next_configuration:
        start, end = seconds(schedule.switch_window_start), seconds(schedule.switch_window_end)
        if end > start:
            ax.axvspan(start, end, color="tab:orange", alpha=0.08)
        ax.axvline(seconds(schedule.switch_time), color="tab:orange", lw=1.5)
    ax.set_yticks(
        range(len(arrivals)),
        [a.callsign for a in arrivals],
        fontsize=6 if len(arrivals) > 40 else 7,
    )
    ax.set_ylim(-0.8, len(arrivals) - 0.2)
    times = [seconds(a.landing_time) for a in arrivals] + [
        seconds(a.nominal_landing_time) for a in arrivals
    ]
    clock_axis(ax.xaxis, min(times), max(times))
    configuration = "/".join(schedule.current_configuration)
    switch = (
        f", switch to {'/'.join(schedule.next_configuration)} at "
        f"{clock(seconds(schedule.switch_time))}"
        if schedule.next_configuration
        else ""
    )
    ax.set(
        xlabel="sim time (landing)",
        ylabel="aircraft (by planned landing)",
        title=f"Schedule {schedule.schedule_id} at {clock(seconds(schedule.header.stamp))}: "
        f"{configuration}{switch}; total delay {schedule.total_delay / MINUTE:.1f} min, "
        f"{schedule.total_holds} holds, cost {schedule.cost / MINUTE:.1f} min"
        + (" (stale)" if schedule.stale else "")
        + (
            f" (not proven optimal: gap {100 * schedule.optimality_gap:.1f} %)"
            if schedule.status == 5 and not schedule.stale
            else ""
        ),
    )
    handles = [
        Line2D([], [], marker="o", mfc="white", mec="grey", ls="none", label="nominal landing"),
        Line2D([], [], marker="o", color="grey", ls="none", label="planned landing"),
        Line2D([], [], marker="s", color="grey", ls="none", label="planned, frozen"),
    ]
    handles += [Line2D([], [], color=colours[r], lw=3, label=f"runway {r}") for r in runways]
    if schedule.next_configuration:
        handles.append(
            Line2D([], [], color="tab:orange", lw=1.5, label="switch time (window shaded)")
        )
    ax.legend(handles=handles, loc="upper left", fontsize=7)
    ax.grid(axis="x", alpha=0.3)


def _draw_sweep(ax, sweep: Any | None) -> tuple[np.ndarray, np.ndarray, float | None]:
    """J(t_s) of the re-solve that chose the switch, its choice starred; (times, costs, chosen
    time)."""
    if sweep is None:
        ax.axis("off")
        ax.text(
            0.5,
            0.5,
            "J(t_s) not drawn:\nno re-solve in the recording weighed\nmore than one switch time",
            ha="center",
            va="center",
            fontsize=9,
            transform=ax.transAxes,
        )
        return np.zeros(0), np.zeros(0), None
    times, costs = _candidates(sweep)
    chosen = seconds(sweep.switch_time)
    finite = np.isfinite(costs)
    ax.plot(
        times[finite],
        costs[finite] / MINUTE,
        "o-",
        color="tab:purple",
        markersize=3,
        label="J(t_s)",
    )
    if (~finite).any():
        level = np.min(costs[finite]) / MINUTE if finite.any() else 0.0
        ax.plot(
            times[~finite],
            np.full((~finite).sum(), level),
            "x",
            color="tab:red",
            label="infeasible",
        )
    at = int(np.argmin(np.abs(times - chosen)))
    ax.plot(
        chosen,
        costs[at] / MINUTE,
        "*",
        color="tab:orange",
        markersize=13,
        mec="black",
        mew=0.5,
        label=f"chosen t_s = {clock(chosen)}",
        ls="none",
    )
    clock_axis(ax.xaxis, float(times[0]), float(times[-1]))
    ax.set(xlabel="switch time t_s", ylabel="J(t_s) [min]")
    ax.set_title(
        f"Cost of each switch time, schedule {sweep.schedule_id} at "
        f"{clock(seconds(sweep.header.stamp))} "
        f"({'/'.join(sweep.current_configuration)} -> {'/'.join(sweep.next_configuration)})",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return times, costs, chosen


def _draw_history(ax, switching: list[Any]) -> tuple[np.ndarray, np.ndarray]:
    """The switch time each feasible re-solve chose, against the time of the re-solve."""
    made = np.array([seconds(s.header.stamp) for s in switching], dtype=float)
    chosen = np.array([seconds(s.switch_time) for s in switching], dtype=float)
    if not switching:
        ax.axis("off")
        ax.text(
            0.5,
            0.5,
            "no switch planned in the recording",
            ha="center",
            va="center",
            fontsize=9,
            transform=ax.transAxes,
        )
        return made, chosen
    window_start = np.array([seconds(s.switch_window_start) for s in switching])
    window_end = np.array([seconds(s.switch_window_end) for s in switching])
    shown = window_end > window_start
    if shown.any():
        ax.fill_between(
            made,
            np.where(shown, window_start, chosen),
            np.where(shown, window_end, chosen),
            step="post",
            color="tab:orange",
            alpha=0.1,
            lw=0,
            label="switch window",
        )
    ax.plot(
        made,
        chosen,
        "o-",
        color="tab:orange",
        markersize=3,
        lw=0.8,
        drawstyle="steps-post",
        label="chosen switch time",
    )
    low = (
        float(min(chosen.min(), window_start[shown].min() if shown.any() else chosen.min()))
        - MINUTE
    )
    high = (
        float(max(chosen.max(), window_end[shown].max() if shown.any() else chosen.max())) + MINUTE
    )
    ax.set_ylim(low, high)
    clock_axis(ax.xaxis, float(made.min()), float(made.max()))
    clock_axis(ax.yaxis, low, high)
    ax.set(xlabel="re-solve at", ylabel="switch time")
    ax.set_title(f"Switch time chosen at each of {len(switching)} re-solves", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return made, chosen


def render_runway(recording: Recording, path: Path) -> RunwayDrawing | None:
    """Write ``runway.png`` (package docstring); None when there is nothing to draw."""
    schedules = [m for _, m in recording.messages("/runway/schedule") if m.arrivals]
    if not schedules:
        LOG.info("runway.png skipped: no /runway/schedule with arrivals in the recording")
        return None
    usable = [m for m in schedules if not m.stale and m.status in SCHEDULED]
    schedule = (usable or schedules)[-1]
    switching = [m for m in usable if m.next_configuration]
    swept = [m for m in switching if _candidates(m)[0].size > 1]
    sweep = swept[-1] if swept else None

    # a readable line per aircraft
    rows_height = min(9.0, max(4.5, 0.12 * len(schedule.arrivals)))
    fig = figure(11.0, rows_height + 3.4)
    axes = fig.subplot_mosaic(
        [["schedule", "schedule"], ["sweep", "history"]], height_ratios=[rows_height, 3.0]
    )
    _draw_schedule(axes["schedule"], schedule)
    times, costs, chosen = _draw_sweep(axes["sweep"], sweep)
    made, switch_times = _draw_history(axes["history"], switching)
    fig.savefig(path, dpi=DPI)
    LOG.info(
        "wrote %s (schedule %d, %d arrivals, J(t_s) of schedule %s, %d re-solves with a switch)",
        path,
        schedule.schedule_id,
        len(schedule.arrivals),
        sweep.schedule_id if sweep is not None else "-",
        len(switching),
    )
    return RunwayDrawing(
        path,
        int(schedule.schedule_id),
        seconds(schedule.switch_time) if schedule.next_configuration else None,
        int(sweep.schedule_id) if sweep is not None else 0,
        times,
        costs,
        chosen,
        made,
        switch_times,
    )
