"""The simulation's aircraft states as serialized ``atm_msgs/AircraftStateArray`` messages.

:class:`StateStream` keeps one record template per en-route aircraft
(:mod:`atm_common.state_codec`) and makes a new one only when that aircraft's labels change
(it appeared, or its remaining route did: ``Simulation.labels_version``); every message is
then the templates joined with the step's numbers written in as columns
(``Simulation.en_route_numbers``). Arrivals, a few dozen at most, are written afresh from
their snapshots. The bytes are what ``serialize_message`` of the message that
``atm_common.conversions.StateArrayBuilder`` builds from ``Simulation.snapshot()`` would
read as (the simulator node checks this on its first message, see
:func:`atm_common.state_codec.rclpy_disagrees`).
"""

from __future__ import annotations

import numpy as np

from atm_common.aircraft import AircraftSnapshot
from atm_common.state_codec import N_DOUBLES, Record, RecordTable, make_record

from .engine import Simulation


def snapshot_numbers(snapshot: AircraftSnapshot) -> list[float]:
    """The eleven float64 of a snapshot in message order (state_codec.DOUBLE_FIELDS)."""
    return [
        *snapshot.position,
        snapshot.true_airspeed,
        *snapshot.ground_velocity,
        snapshot.heading,
        snapshot.turn_rate,
        snapshot.flight_path_angle,
        snapshot.mass,
    ]


def snapshot_record(snapshot: AircraftSnapshot, phase: int = 0) -> Record:
    """A snapshot's record, every field written (holds above 255 sent as 255, as the message
    builder does)."""
    return make_record(
        snapshot.callsign,
        snapshot.wake_category,
        snapshot.icao_type,
        snapshot_numbers(snapshot),
        snapshot.flight_mode,
        snapshot.edge_from,
        snapshot.edge_to,
        snapshot.edge_progress,
        snapshot.route,
        min(snapshot.holds_remaining, 255),
        snapshot.runway,
        snapshot.entry_time,
        phase=phase,
    )


class StateStream:
    """Serialized state messages of one simulation, cheap to make again every publication.

    Args:
        sim: the simulation.
        frame_id: ENU frame of the messages' header.
    """

    def __init__(self, sim: Simulation, frame_id: str) -> None:
        self.sim = sim
        self.frame_id = frame_id
        self._table = RecordTable()
        self._fleet_version = -1
        self._versions = np.zeros(0, dtype=np.int64)
        # callsign -> (labels version, template) of every en-route aircraft in the table
        self._templates: dict[str, tuple[int, Record]] = {}
        # the first aircraft's record at the other phase: ((callsign, version, phase), record)
        self._first: tuple[tuple[str, int, int], Record] | None = None

    def _template(self, index: int, phase: int = 0) -> Record:
        callsign, wake, icao_type, route = self.sim.en_route_labels(index)
        return make_record(
            callsign, wake, icao_type, np.zeros(N_DOUBLES), 0, route=route, phase=phase
        )

    def _refresh(self) -> None:
        """Bring the templates up to date with the fleet and its labels."""
        sim = self.sim
        versions = sim.labels_version
        if sim.fleet_version != self._fleet_version:
            templates: dict[str, tuple[int, Record]] = {}
            records = []
            for index, (callsign, version) in enumerate(zip(sim.callsigns, versions.tolist())):
                kept = self._templates.get(callsign)
                if kept is None or kept[0] != version:
                    kept = (version, self._template(index))
                templates[callsign] = kept
                records.append(kept[1])
            self._templates = templates
            self._table.reset(records)
            self._fleet_version = sim.fleet_version
        else:
            for index in np.flatnonzero(versions != self._versions).tolist():
                record = self._template(index)
                self._templates[sim.callsigns[index]] = (int(versions[index]), record)
                self._table.set(index, record)
        self._versions = versions.copy()

    def serialized(self) -> bytes:
        """The states now: en-route aircraft first, then arrivals (as ``Simulation.snapshot``)."""
        self._refresh()
        sim = self.sim
        arrivals = sim.arrival_snapshots()
        n = len(sim.callsigns)

        def first_record(phase: int) -> Record:
            if not n:
                return snapshot_record(arrivals[0], phase)
            key = (sim.callsigns[0], int(sim.labels_version[0]), phase)
            if self._first is None or self._first[0] != key:
                self._first = (key, self._template(0, phase))
            return self._first[1]

        if not arrivals:
            return self._table.encode(
                sim.time, self.frame_id, sim.en_route_numbers(), sim.mode, first_record
            )
        return self._table.encode(
            sim.time,
            self.frame_id,
            sim.en_route_numbers(),
            sim.mode,
            first_record,
            extra=[snapshot_record(a) for a in arrivals],
            extra_doubles=np.array([snapshot_numbers(a) for a in arrivals]).reshape(-1, N_DOUBLES),
            extra_modes=np.array([a.flight_mode for a in arrivals], dtype=int),
        )
