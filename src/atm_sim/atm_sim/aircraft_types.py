"""Wake category, type and mass of a recorded aircraft from its ICAO type designator (OpenAP).

Surveillance data names an aircraft by its ICAO 24-bit address; some tables also carry its
ICAO type designator (``typecode``, e.g. "A320"), and OpenSky's aircraft database maps
addresses to designators. From a designator, OpenAP's aircraft data (shipped with the
``openap`` package, offline; its synonym table maps types it lacks to a similar one) gives the
maximum take-off mass, and the wake category follows the thesis's categories (Table 5.1, the
FAA's): B757 for the Boeing 757 (B752, B753); HEAVY from a maximum take-off mass of 300,000 lb
(136,078 kg); SMALL up to 41,000 lb (18,597 kg); LARGE between. The mass is the simulator's
en-route convention, 80 % of the maximum take-off mass (:mod:`atm_sim.performance`).

An aircraft without a designator, or with one OpenAP does not know even by synonym, gets the
documented default: designator ``ZZZZ`` (ICAO Doc 8643's "no designator assigned", so the
message itself carries the flag), wake category LARGE (the airliners that fill en-route
airspace) and the simulator's fallback mass of that category; :attr:`AircraftType.known` is
False and the replay counts such aircraft on /diagnostics.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass
from pathlib import Path

from atm_common.airspace import WakeCategory

from .performance import FALLBACK_MASS

#: ICAO Doc 8643 designator for an aircraft type without one.
UNKNOWN_TYPE = "ZZZZ"
DEFAULT_WAKE_CATEGORY = WakeCategory.LARGE
POUND = 0.45359237  # [kg]
HEAVY_MTOW = 300_000 * POUND  # [kg] from this on, HEAVY
SMALL_MTOW = 41_000 * POUND  # [kg] up to this, SMALL
B757_TYPES = frozenset({"B752", "B753"})
EN_ROUTE_MASS_FRACTION = 0.8


@dataclass(frozen=True)
class AircraftType:
    """What the replay publishes about an aircraft's type.

    Attributes:
        icao_type: the designator ("ZZZZ" when unknown).
        wake_category: WakeCategory value.
        mass: [kg].
        known: OpenAP knows the type (directly or by synonym).
        source: where the data came from: "openap A320", "openap synonym e145 for AT72",
            or "default".
    """

    icao_type: str
    wake_category: int
    mass: float
    known: bool
    source: str


DEFAULT_TYPE = AircraftType(
    UNKNOWN_TYPE,
    int(DEFAULT_WAKE_CATEGORY),
    FALLBACK_MASS[DEFAULT_WAKE_CATEGORY],
    False,
    "default",
)


def wake_category(icao_type: str, max_takeoff_mass: float) -> WakeCategory:
    """The thesis's (FAA) wake category of a type with this maximum take-off mass [kg]."""
    if icao_type.upper() in B757_TYPES:
        return WakeCategory.B757
    if max_takeoff_mass >= HEAVY_MTOW:
        return WakeCategory.HEAVY
    if max_takeoff_mass <= SMALL_MTOW:
        return WakeCategory.SMALL
    return WakeCategory.LARGE


@functools.lru_cache(maxsize=4096)
def aircraft_type(designator: str) -> AircraftType:
    """The type data of an ICAO designator ("" or unknown to OpenAP: DEFAULT_TYPE)."""
    code = designator.strip().upper()
    if not code or code == UNKNOWN_TYPE or not code.isalnum() or len(code) > 4:
        return DEFAULT_TYPE
    from openap import prop

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            data = prop.aircraft(code, use_synonym=True)
        except Exception:  # noqa: BLE001 - OpenAP raises plain exceptions for unknown types
            return DEFAULT_TYPE
    synonym = next((str(w.message) for w in caught if "synonym" in str(w.message)), "")
    mtow = float(data.get("mtow") or 0.0)
    if mtow <= 0.0:
        return DEFAULT_TYPE
    source = f"openap {synonym.split('using ', 1)[-1]}" if synonym else f"openap {code}"
    return AircraftType(
        code, int(wake_category(code, mtow)), EN_ROUTE_MASS_FRACTION * mtow, True, source
    )


def read_type_database(path: Path | str) -> dict[str, str]:
    """icao24 -> ICAO type designator from a CSV with ``icao24`` and ``typecode`` columns (the
    layout of OpenSky's aircraft database); rows without a designator are left out.

    Raises:
        ValueError: the file cannot be read or lacks those columns.
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    try:
        table = pacsv.read_csv(
            str(path),
            convert_options=pacsv.ConvertOptions(
                include_columns=["icao24", "typecode"],
                column_types={"icao24": pa.string(), "typecode": pa.string()},
            ),
            parse_options=pacsv.ParseOptions(invalid_row_handler=lambda row: "skip"),
        )
    except (OSError, pa.ArrowInvalid, pa.ArrowKeyError) as error:
        raise ValueError(f"aircraft type database {path}: {error}") from None
    return {
        str(address).strip().lower(): str(code).strip().upper()
        for address, code in zip(
            table.column("icao24").to_pylist(), table.column("typecode").to_pylist()
        )
        if address and code and str(code).strip()
    }
