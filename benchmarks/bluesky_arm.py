#!/usr/bin/env python3
"""The BlueSky arm of the conflict-resolution benchmark: flies encounters in BlueSky 1.1.1.

Runs in BlueSky's own virtual environment (bluesky-simulator, numpy, standard library),
started by ``benchmarks/_bluesky.py`` as

    VENV/bin/python benchmarks/bluesky_arm.py INPUT.json OUTPUT.json

with the working folder holding the ``settings.cfg`` BlueSky reads (``prefer_compiled =
False`` among others; see ``_bluesky.py``). INPUT holds ``{"settings": {...},
"encounters": [...]}`` as described in ``_bluesky.run_bluesky_encounters``; OUTPUT gets
``{"bluesky_version", "settings", "how", "init_s", "encounters": [...]}``.

Everything at the edges is SI in a local east-north frame about ``ORIGIN``; inside it is
BlueSky's (deg, ft, kt, compass headings). Positions go ENU -> lat/lon with BlueSky's
``geo.qdrpos`` (corrected so that ``geo.qdrdist`` returns the same bearing and distance:
the round trip ENU -> lat/lon -> ENU is exact to well under a millimetre) and back with
``geo.qdrdist``. Headings and the wind are turned by the local grid convergence (the angle
between the frame's north and the meridian at the aircraft), which reaches 0.75 deg 100 km
east of the origin at latitude 40.

Each encounter is flown from a reset simulation, detached (no networking), stepped with
``bs.sim.step()`` at ``sim_dt_s``:

* conflict detection ``STATEBASED`` (the Python one, not the compiled ``CSTATEBASED``),
  ``ZONER`` = protected radius, ``ZONEDH`` = half zone height, ``DTLOOK`` = look-ahead,
  ASAS updated every ``asas_dt`` = 1 s of sim time (BlueSky's default);
* resolution ``RESO MVP`` (BlueSky's defaults: horizontal, speed and heading, margin
  ``asas_marh`` 1.05, no priority rules) or ``RESO OFF`` (detection only);
* ``fix_mvp_speed_cap`` (default on): MVP caps its commanded speed with the TAS envelope;
  BlueSky 1.1.1 caps it with the CAS one (``perf.vmax`` is a CAS with OpenAP), which at
  FL350 slows every resolving A320 from 450 to 317 kt TAS (see ``_fix_mvp_speed_cap``);
* recovery: BlueSky's own ``ConflictResolution.resumenav``: once a pair is past its CPA
  and out of the zone, ASAS is released and the aircraft is sent DIRECT to the route's
  best active waypoint (``Route.findact``);
* no turbulence (``NOISE OFF``) and no wind of BlueSky's own;
* the given disturbance applied inside every step from t to t + dt, with the values of
  period ``floor(t / period_s)`` (zero past the end of the arrays; a warning says so):
  after BlueSky's heading update (``Traffic.update_airspeed``) the heading is turned by
  ``turn_noise * dt`` (counter-clockwise positive, as ENU yaw), so that the step's ground
  velocity and position use the disturbed heading; after BlueSky's position update
  (``Traffic.update_pos``) the aircraft is moved by ``wind * dt`` (latitude and longitude,
  as ``update_pos`` itself does). The autopilot (LNAV, or ASAS while a resolution is
  active) steers back from the next step on, turning at its bank limit. BlueSky's state
  velocity does not include the disturbance wind, so its detection does not see it (as
  BlueSky with a wind field it does not know).
"""

from __future__ import annotations

import json
import math
import pathlib
import sys
import time
from typing import Any

import numpy as np

#: Latitude and longitude of the ENU origin [deg].
ORIGIN = (40.0, -74.0)
NM = 1852.0
FT = 0.3048
KT = 1852.0 / 3600.0
#: Length of the step used to turn directions between the ENU frame and the local meridian [m].
_DIRECTION_PROBE_M = 100.0


class BlueSkyError(RuntimeError):
    """BlueSky refused a command or did not do what it was told."""


# --------------------------------------------------------------------------- geometry
class Frame:
    """Conversions between the local ENU frame about ORIGIN and BlueSky's lat/lon, with its geo
    functions."""

    def __init__(self, geo, origin: tuple[float, float] = ORIGIN) -> None:
        self.geo = geo
        self.lat0, self.lon0 = origin

    def to_enu(self, lat, lon) -> tuple[np.ndarray, np.ndarray]:
        """Latitude, longitude [deg] (scalars or arrays) -> east, north [m] (bearing and distance
        from ORIGIN)."""
        lat = np.asarray(lat, dtype=float)
        lon = np.asarray(lon, dtype=float)
        qdr, dist_nm = self.geo.qdrdist(self.lat0, self.lon0, lat, lon)
        # arccos of 1 + rounding at the origin
        dist = np.nan_to_num(np.asarray(dist_nm, dtype=float)) * NM
        qdr = np.radians(np.asarray(qdr, dtype=float))
        return dist * np.sin(qdr), dist * np.cos(qdr)

    def to_lat_lon(self, east: float, north: float) -> tuple[float, float]:
        """East, north [m] -> latitude, longitude [deg]: qdrpos, corrected until qdrdist gives the
        same back."""
        distance = math.hypot(east, north)
        if distance < 1e-9:
            return self.lat0, self.lon0
        bearing = math.degrees(math.atan2(east, north))
        aim_bearing, aim_distance = bearing, distance
        lat, lon = self.lat0, self.lon0
        for _ in range(8):
            lat, lon = (
                float(v)
                for v in self.geo.qdrpos(self.lat0, self.lon0, aim_bearing, aim_distance / NM)
            )
            e, n = (float(v) for v in self.to_enu(lat, lon))
            error_distance = math.hypot(e, n) - distance
            error_bearing = (math.degrees(math.atan2(e, n)) - bearing + 180.0) % 360.0 - 180.0
            if abs(error_distance) < 1e-6 and abs(error_bearing) * distance < 1e-4:
                break
            aim_distance -= error_distance
            aim_bearing -= error_bearing
        return lat, lon

    def convergence(self, lat, lon) -> np.ndarray:
        """Bearing of the local meridian's north in the ENU frame [rad, clockwise from the frame's
        north]."""
        lat = np.asarray(lat, dtype=float)
        lon = np.asarray(lon, dtype=float)
        lat2, lon2 = self.geo.qdrpos(lat, lon, 0.0, _DIRECTION_PROBE_M / NM)
        e1, n1 = self.to_enu(lat, lon)
        e2, n2 = self.to_enu(lat2, lon2)
        return np.arctan2(e2 - e1, n2 - n1)

    def yaw_to_compass(self, yaw, lat, lon) -> np.ndarray:
        """ENU yaw [rad, 0 = east, ccw] at the given place -> compass heading [deg, local north,
        cw]."""
        grid_bearing = math.pi / 2.0 - np.asarray(yaw, dtype=float)
        return np.degrees(grid_bearing - self.convergence(lat, lon)) % 360.0

    def compass_to_yaw(self, compass_deg, lat, lon) -> np.ndarray:
        """Compass heading [deg] at the given place -> ENU yaw [rad] in (-pi, pi]."""
        grid_bearing = np.radians(np.asarray(compass_deg, dtype=float)) + self.convergence(
            lat, lon
        )
        yaw = math.pi / 2.0 - grid_bearing
        return np.angle(np.exp(1j * yaw))

    def vector_to_local(self, ve, vn, lat, lon) -> tuple[np.ndarray, np.ndarray]:
        """An ENU vector (east, north) at the given place -> (east, north) along the local
        meridian."""
        c = self.convergence(lat, lon)
        ve = np.asarray(ve, dtype=float)
        vn = np.asarray(vn, dtype=float)
        return ve * np.cos(c) - vn * np.sin(c), vn * np.cos(c) + ve * np.sin(c)


# --------------------------------------------------------------------------- BlueSky session
class Session:
    """One BlueSky process: initialised once, reset for every encounter."""

    def __init__(self, workdir: pathlib.Path, settings: dict[str, Any]) -> None:
        started = time.perf_counter()
        import bluesky as bs

        bs.init(
            mode="sim",
            detached=True,
            workdir=str(workdir),
            configfile=str(workdir / "settings.cfg"),
        )
        from bluesky import stack
        from bluesky.stack import simstack
        from bluesky.tools import aero, geo

        self.bs, self.stack, self.simstack, self.aero, self.geo = bs, stack, simstack, aero, geo
        self.init_s = time.perf_counter() - started
        self.settings = settings
        self.frame = Frame(geo)
        compiled = bool(getattr(bs.settings, "prefer_compiled", True))
        if compiled or not geo.kwikqdrdist_matrix.__module__.endswith("_geo"):
            raise BlueSkyError(
                "BlueSky uses its compiled geo functions (their kwikqdrdist_matrix returns one "
                "bearing "
                f"both ways in 1.1.1): prefer_compiled = {bs.settings.prefer_compiled}, "
                f"kwikqdrdist_matrix from {geo.kwikqdrdist_matrix.__module__}"
            )
        # Detached, BlueSky's echoes go to a Node.send that drops them: keep them to check the
        # commands.
        self.messages: list[tuple[Any, Any]] = []
        bs.net.send = lambda topic, data="", to_group=b"": self.messages.append((topic, data))
        self.cd_times: list[float] = []
        self.cr_times: list[float] = []

    # ------------------------------------------------------------------ commands
    def command(self, line: str) -> str:
        """Stack and process one command; raise BlueSkyError when BlueSky refuses or does not know
        it."""
        self.messages.clear()
        self.stack.stack(line)
        self.simstack.process()
        texts = []
        for topic, data in self.messages:
            if topic in (b"STACK", "STACK"):
                raise BlueSkyError(
                    f"BlueSky does not know the command {line!r} (forwarded to a GUI)"
                )
            if topic in ("ECHO", b"ECHO") and isinstance(data, dict):
                text = str(data.get("text", ""))
                if (
                    data.get("flags", 0) != 0
                    or text.startswith(("Syntax error", "Error", "Unknown"))
                    or "doesn't exist" in text
                    or "not added" in text
                ):
                    raise BlueSkyError(f"BlueSky refused {line!r}: {text}")
                texts.append(text)
        return "\n".join(texts)

    def _wrap_asas(self) -> None:
        """Time the conflict detection and resolution updates (the selected methods behind their
        proxies)."""
        traf = self.bs.traf
        for proxy, times in ((traf.cd, self.cd_times), (traf.cr, self.cr_times)):
            current = proxy.__dict__.get("update") or proxy.update
            # not a wrapper of a wrapper after a reset
            original = getattr(current, "_timed_original", current)

            def timed(*args, _original=original, _times=times, **kwargs):
                started = time.perf_counter()
                try:
                    return _original(*args, **kwargs)
                finally:
                    _times.append(time.perf_counter() - started)

            timed._timed_original = original
            proxy.__dict__["update"] = timed

    def _fix_mvp_speed_cap(self, enable: bool) -> None:
        """Let MVP cap its commanded speed with the TAS envelope instead of the CAS one.

        BlueSky 1.1.1's ``MVP.resolve`` clamps the new ground speed (a true airspeed, as
        BlueSky has no wind here) between ``perf.vmin`` and ``perf.vmax``, which the OpenAP
        model keeps as calibrated airspeeds (its own ``limits`` converts TAS to CAS before
        comparing). At FL350 an A320's vmax is 317 kt CAS, so every MVP resolution there
        also slows the aircraft from 450 to 317 kt TAS. With ``enable``, ``perf.vmin`` and
        ``perf.vmax`` hold the TAS envelope (``perf.currentlimits()``, which also applies
        MMO) for the duration of ``resolve`` only.
        """
        cr = self.bs.traf.cr
        instance = cr.__dict__.get("_refobj", cr)
        current = instance.__dict__.get("resolve")
        original = getattr(current, "_fixed_original", None)
        if original is not None and not enable:  # undo the wrapper of an earlier encounter
            del instance.__dict__["resolve"]
            return
        if original is not None or not enable:
            return
        original = type(instance).resolve.__get__(instance)

        def resolve(conf, ownship, intruder, _original=original):
            perf = ownship.perf
            cas_limits = perf.vmin, perf.vmax
            tas_min, tas_max = perf.currentlimits()[:2]
            perf.vmin, perf.vmax = (
                np.asarray(tas_min, dtype=float),
                np.asarray(tas_max, dtype=float),
            )
            try:
                return _original(conf, ownship, intruder)
            finally:
                perf.vmin, perf.vmax = cas_limits

        resolve._fixed_original = original
        instance.__dict__["resolve"] = resolve

    # ------------------------------------------------------------------ one encounter
    def fly(self, encounter: dict[str, Any]) -> dict[str, Any]:
        bs, aero, frame, s = self.bs, self.aero, self.frame, self.settings
        bs.sim.reset()
        self.cd_times.clear()
        self.cr_times.clear()
        sim_dt = float(s["sim_dt_s"])
        self.command(f"DT {sim_dt!r}")
        self.command("NOISE OFF")
        self.command("ASAS STATEBASED")
        self.command("RESO MVP" if s["resolution"] else "RESO OFF")
        self.command(f"ZONER {s['protected_radius_m'] / NM!r}")
        self.command(f"ZONEDH {s['zone_half_height_m'] / FT!r}")
        self.command(f"DTLOOK {float(s['lookahead_s'])!r}")
        if s["resolution"]:
            self._fix_mvp_speed_cap(bool(s.get("fix_mvp_speed_cap", True)))

        aircraft = encounter["aircraft"]
        callsigns = [str(a["callsign"]).upper() for a in aircraft]
        if len(set(callsigns)) != len(callsigns):
            raise BlueSkyError(
                f"encounter {encounter.get('id')}: callsigns repeat (BlueSky ids are upper case)"
            )
        tas_error_kt = {}
        waypoints: dict[str, list[dict[str, Any]]] = {}
        for a, callsign in zip(aircraft, callsigns):
            east, north = (float(v) for v in a["position"])
            lat, lon = frame.to_lat_lon(east, north)
            altitude_ft = float(a["altitude"]) / FT
            compass = float(frame.yaw_to_compass(float(a["heading"]), lat, lon))
            # CRE takes the calibrated airspeed [kt]: BlueSky's own conversion from the TAS at that
            # altitude.
            cas_kt = float(aero.vtas2cas(float(a["tas"]), float(a["altitude"]))) / aero.kts
            self.command(
                f"CRE {callsign} {a.get('icao_type', 'A320')} {lat:.9f} {lon:.9f} {compass:.6f} "
                f"{altitude_ft:.4f} {cas_kt:.6f}"
            )
            idx = bs.traf.id2idx(callsign)
            if idx < 0:
                raise BlueSkyError(f"CRE {callsign} did not create the aircraft")
            tas_error_kt[callsign] = abs(float(bs.traf.tas[idx]) - float(a["tas"])) / KT
            if tas_error_kt[callsign] > 1.0:
                raise BlueSkyError(
                    f"{callsign}: TAS {bs.traf.tas[idx] / KT:.2f} kt after CRE, "
                    f"asked {float(a['tas']) / KT:.2f} kt"
                )
            waypoints[callsign] = []
            for name, we, wn in a.get("route", []):
                wlat, wlon = frame.to_lat_lon(float(we), float(wn))
                self.command(f"ADDWPT {callsign} {wlat:.9f} {wlon:.9f}")
                waypoints[callsign].append(
                    {
                        "name": str(name),
                        "bluesky_name": bs.traf.ap.route[idx].wpname[-1],
                        "lat": wlat,
                        "lon": wlon,
                    }
                )
            if a.get("route"):
                self.command(f"LNAV {callsign} ON")
            self.command(f"VNAV {callsign} OFF")
        if bs.traf.ntraf != len(aircraft):
            raise BlueSkyError(f"{bs.traf.ntraf} aircraft in BlueSky, {len(aircraft)} asked")
        self._wrap_asas()

        disturbance = encounter.get("disturbance") or {}
        period = float(disturbance.get("period_s") or 0.0)
        wind = {
            str(k).upper(): np.asarray(v, dtype=float).reshape(-1, 2)
            for k, v in (disturbance.get("wind") or {}).items()
        }
        noise = {
            str(k).upper(): np.asarray(v, dtype=float).reshape(-1)
            for k, v in (disturbance.get("turn_noise") or {}).items()
        }
        if (wind or noise) and period <= 0.0:
            raise BlueSkyError(
                f"encounter {encounter.get('id')}: disturbance without a positive period_s"
            )
        unknown = (set(wind) | set(noise)) - set(callsigns)
        if unknown:
            raise BlueSkyError(
                f"encounter {encounter.get('id')}: disturbance for unknown aircraft "
                f"{sorted(unknown)}"
            )
        index = [bs.traf.id2idx(c) for c in callsigns]

        traf = bs.traf
        flown_periods = [0]  # how many disturbance periods the flight reached

        def period_index() -> int:
            # Inside traf.update the clock already reads t0 + dt: the step runs from t0.
            k = int(math.floor((float(bs.sim.simt) - sim_dt) / period + 1e-9)) if period > 0 else 0
            flown_periods[0] = max(flown_periods[0], k + 1)
            return k

        update_airspeed = type(traf).update_airspeed.__get__(traf)
        update_pos = type(traf).update_pos.__get__(traf)

        def disturbed_airspeed() -> None:
            """BlueSky's heading (and speed) update, then the turn noise of this step on top of
            it."""
            update_airspeed()
            k = period_index()
            for callsign, i in zip(callsigns, index):
                rates = noise.get(callsign)
                if rates is not None and k < len(rates):
                    # ENU yaw rate (ccw positive) [rad/s]: the compass heading decreases.
                    traf.hdg[i] = (
                        float(traf.hdg[i]) - math.degrees(float(rates[k]) * sim_dt)
                    ) % 360.0

        def disturbed_pos() -> None:
            """BlueSky's position update, then the displacement by this step's wind."""
            update_pos()
            k = period_index()
            for callsign, i in zip(callsigns, index):
                vectors = wind.get(callsign)
                if vectors is not None and k < len(vectors):
                    le, ln = (
                        float(v)
                        for v in frame.vector_to_local(
                            vectors[k][0], vectors[k][1], traf.lat[i], traf.lon[i]
                        )
                    )
                    traf.lat[i] += math.degrees(sim_dt * ln / aero.Rearth)
                    traf.lon[i] += math.degrees(sim_dt * le / traf.coslat[i] / aero.Rearth)
                    traf.coslat[i] = math.cos(math.radians(traf.lat[i]))

        # Instance attributes in front of Traffic's methods, for this encounter only (removed
        # below).
        traf.update_airspeed = disturbed_airspeed if noise else update_airspeed
        traf.update_pos = disturbed_pos if wind else update_pos

        tracks = {c: {"t": [], "e": [], "n": [], "heading": [], "tas": []} for c in callsigns}

        def record(t: float) -> None:
            traf = bs.traf
            lat = np.array([traf.lat[i] for i in index])
            lon = np.array([traf.lon[i] for i in index])
            east, north = frame.to_enu(lat, lon)
            yaw = frame.compass_to_yaw(np.array([traf.hdg[i] for i in index]), lat, lon)
            for j, callsign in enumerate(callsigns):
                track = tracks[callsign]
                track["t"].append(round(t, 9))
                track["e"].append(float(east[j]))
                track["n"].append(float(north[j]))
                track["heading"].append(float(yaw[j]))
                track["tas"].append(float(traf.tas[index[j]]))

        step_s = float(s["step_s"])
        steps_per_sample = max(1, int(round(step_s / sim_dt)))
        n_steps = int(round(float(s["duration_s"]) / sim_dt))
        pair_first: dict[str, float] = {}
        was_active = np.zeros(len(callsigns), dtype=bool)
        episodes = {c: 0 for c in callsigns}
        active_updates = {c: 0 for c in callsigns}
        heading_commands = {c: 0 for c in callsigns}
        max_deviation = {c: 0.0 for c in callsigns}
        last_command = {c: None for c in callsigns}
        n_cd = 0
        record(0.0)
        started = time.perf_counter()
        for step in range(n_steps):
            t0 = step * sim_dt
            before = len(self.cd_times)
            bs.sim.step()
            if bs.sim.state != bs.OP:
                raise BlueSkyError(
                    f"BlueSky is not running (state {bs.sim.state}) at t = {t0:.1f} s"
                )
            if len(self.cd_times) > before:  # ASAS ran this step, on the states at t0
                n_cd += 1
                for pair in bs.traf.cd.confpairs_unique:
                    key = "|".join(sorted(pair))
                    pair_first.setdefault(key, round(t0, 9))
                active = np.array([bool(bs.traf.cr.active[i]) for i in index])
                for j, callsign in enumerate(callsigns):
                    i = index[j]
                    if active[j]:
                        active_updates[callsign] += 1
                        commanded = float(bs.traf.cr.trk[i])
                        deviation = abs(
                            (commanded - float(bs.traf.ap.trk[i]) + 180.0) % 360.0 - 180.0
                        )
                        max_deviation[callsign] = max(max_deviation[callsign], deviation)
                        previous = last_command[callsign]
                        if (
                            previous is None
                            or abs((commanded - previous + 180.0) % 360.0 - 180.0) > 0.5
                        ):
                            heading_commands[callsign] += 1
                            last_command[callsign] = commanded
                        if not was_active[j]:
                            episodes[callsign] += 1
                    else:
                        last_command[callsign] = None
                was_active = active
            if (step + 1) % steps_per_sample == 0:
                record((step + 1) * sim_dt)
        wall = time.perf_counter() - started
        for name in ("update_airspeed", "update_pos"):
            traf.__dict__.pop(name, None)
        if bs.traf.ntraf != len(callsigns) or [bs.traf.id2idx(c) for c in callsigns] != index:
            raise BlueSkyError("aircraft were deleted or reordered during the run")

        n = len(callsigns)
        pairs_checked = n * (n - 1) // 2
        cd = np.array(self.cd_times)
        cr = np.array(self.cr_times)
        per_update = cd + cr if len(cr) == len(cd) else cd
        warnings = []
        for name, arrays in (("wind", wind), ("turn_noise", noise)):
            short = sorted(c for c, v in arrays.items() if len(v) < flown_periods[0])
            if short:
                warnings.append(
                    f"{name} arrays of {short} cover fewer than the {flown_periods[0]} periods "
                    "flown; "
                    "zero was used past their end"
                )
        return {
            "id": encounter.get("id"),
            "tracks": tracks,
            "conflict_start_s": min(pair_first.values()) if pair_first else None,
            "conflict_start_s_per_pair": pair_first,
            "resolution_commands": episodes,
            "resolution_detail": {
                c: {
                    "episodes": episodes[c],
                    "asas_active_updates": active_updates[c],
                    "heading_commands": heading_commands[c],
                    "max_commanded_heading_change_deg": round(max_deviation[c], 4),
                }
                for c in callsigns
            },
            "decision_time_s_per_pair": (
                float(np.mean(per_update)) / pairs_checked
                if pairs_checked and len(per_update)
                else None
            ),
            "decision_time": {
                "asas_updates": int(len(cd)),
                "pairs_checked_per_update": pairs_checked,
                "cd_mean_s": float(np.mean(cd)) if len(cd) else None,
                "cr_mean_s": float(np.mean(cr)) if len(cr) else None,
                "how": "wall time of bs.traf.cd.update + bs.traf.cr.update per ASAS update "
                "(time.perf_counter), divided by n(n-1)/2 aircraft pairs",
            },
            "route_waypoints": waypoints,
            "initial_tas_error_kt": {c: round(v, 6) for c, v in tas_error_kt.items()},
            "asas_updates_with_states": n_cd,
            "wall_s": wall,
            "warnings": warnings,
        }


HOW = (
    "BlueSky bluesky-simulator {version}, bs.init(mode='sim', detached=True), settings.cfg with "
    "prefer_compiled = False; per encounter: sim reset, DT, NOISE OFF, ASAS STATEBASED, RESO "
    "MVP|OFF, ZONER, "
    "ZONEDH, DTLOOK, CRE (CAS from the TAS at altitude), ADDWPT per route point, LNAV ON, VNAV "
    "OFF; "
    "bs.sim.step() until duration_s; turn noise added after BlueSky's heading update, wind "
    "displacement after its "
    "position update, in every step"
)


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print("usage: bluesky_arm.py INPUT.json OUTPUT.json", file=sys.stderr)
        return 2
    spec = json.loads(pathlib.Path(argv[1]).read_text())
    settings = dict(spec["settings"])
    settings.setdefault("sim_dt_s", settings["step_s"])
    session = Session(pathlib.Path.cwd(), settings)
    import importlib.metadata

    version = importlib.metadata.version("bluesky-simulator")
    results = []
    for encounter in spec["encounters"]:
        print(f"[bluesky_arm] encounter {encounter.get('id')} ...", flush=True)
        results.append(session.fly(encounter))
    output = {
        "bluesky_version": version,
        "settings": settings,
        "init_s": session.init_s,
        "how": HOW.format(version=version),
        "origin_lat_lon": list(ORIGIN),
        "encounters": results,
    }
    pathlib.Path(argv[2]).write_text(json.dumps(output))
    print(f"[bluesky_arm] {len(results)} encounters written to {argv[2]}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
