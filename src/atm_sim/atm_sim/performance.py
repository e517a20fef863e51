"""Aircraft mass and fuel burn from OpenAP (aircraft performance data, works offline)."""

from __future__ import annotations

import logging

import numpy as np

from atm_common.airspace import WakeCategory
from atm_common.units import FOOT, KNOT, MINUTE

#: Mass when OpenAP does not know the type [kg].
FALLBACK_MASS = {
    WakeCategory.HEAVY: 250_000.0,
    WakeCategory.B757: 100_000.0,
    WakeCategory.LARGE: 65_000.0,
    WakeCategory.SMALL: 12_000.0,
}

_log = logging.getLogger(__name__)


class FuelModel:
    """Initial masses and en-route fuel flow per ICAO type, cached per type.

    Initial mass: 80 % of OpenAP's maximum take-off mass en route, 95 % of its
    maximum landing mass for arrivals; types OpenAP lacks get FALLBACK_MASS and burn
    nothing.
    """

    def __init__(self) -> None:
        self._fuel_flow: dict[str, object | None] = {}
        self._properties: dict[str, dict | None] = {}

    def _props(self, icao_type: str) -> dict | None:
        if icao_type not in self._properties:
            try:
                from openap import prop

                self._properties[icao_type] = prop.aircraft(icao_type)
            except Exception:  # OpenAP raises plain exceptions for unknown types
                _log.info(
                    "OpenAP has no data for %s; using fallback mass, no fuel burn", icao_type
                )
                self._properties[icao_type] = None
        return self._properties[icao_type]

    def _flow_model(self, icao_type: str):
        if icao_type not in self._fuel_flow:
            model = None
            if self._props(icao_type) is not None:
                try:
                    from openap import FuelFlow

                    model = FuelFlow(icao_type)
                except Exception:
                    model = None
            self._fuel_flow[icao_type] = model
        return self._fuel_flow[icao_type]

    def initial_mass(self, icao_type: str, wake: WakeCategory, landing: bool = False) -> float:
        """Initial mass [kg] of an aircraft of ``icao_type``."""
        props = self._props(icao_type)
        if props is None:
            return FALLBACK_MASS[WakeCategory(wake)]
        return float(0.95 * props["mlw"] if landing and props.get("mlw") else 0.8 * props["mtow"])

    def burn(
        self,
        icao_types: list[str],
        mass: np.ndarray,
        airspeed: np.ndarray,
        altitude: np.ndarray,
        vertical_speed: np.ndarray,
        duration: float,
    ) -> np.ndarray:
        """Masses after flying ``duration`` [s] at the given state.

        Args:
            icao_types: one type per aircraft.
            mass: [kg], airspeed: true airspeed [m/s], altitude: [m], vertical_speed: [m/s]; shape
                (n,).

        Returns:
            New masses, shape (n,) [kg], never below the type's operating empty mass.
        """
        new_mass = np.array(mass, dtype=float)
        types = np.array(icao_types, dtype=object)
        for icao_type in set(icao_types):
            model = self._flow_model(icao_type)
            if model is None:
                continue
            members = types == icao_type
            flow = np.asarray(
                model.enroute(
                    mass=new_mass[members],
                    tas=airspeed[members] / KNOT,
                    alt=np.maximum(altitude[members], 0.0) / FOOT,
                    vs=vertical_speed[members] / (FOOT / MINUTE),
                ),
                dtype=float,
            )
            props = self._props(icao_type)
            assert props is not None  # a type has a fuel-flow model only if it has properties
            empty = float(props.get("oew") or 0.0)
            new_mass[members] = np.maximum(
                new_mass[members] - np.nan_to_num(flow) * duration, empty
            )
        return new_mass
