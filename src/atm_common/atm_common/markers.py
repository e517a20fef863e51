"""RViz markers of the simulated scene: aircraft and the true storm cells."""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from .aircraft import AircraftSnapshot, FlightMode
from .conversions import header
from .weather import StormCell

AIRCRAFT_COLOURS = {
    FlightMode.HOLDING: ColorRGBA(r=1.0, g=0.6, b=0.0, a=1.0),
    FlightMode.APPROACH: ColorRGBA(r=0.2, g=0.8, b=0.2, a=1.0),
    FlightMode.LANDED: ColorRGBA(r=0.5, g=0.5, b=0.5, a=1.0),
}
EN_ROUTE_COLOUR = ColorRGBA(r=0.2, g=0.5, b=1.0, a=1.0)
STORM_COLOUR = ColorRGBA(r=0.8, g=0.1, b=0.1, a=0.5)
PROTECTED_COLOUR = ColorRGBA(r=0.8, g=0.1, b=0.1, a=0.15)


def yaw_quaternion(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def ellipse_axes(shape_matrix: np.ndarray) -> tuple[float, float, float]:
    """Semi-axes [m] and orientation [rad] of the first one, from M (x^T M x <= 1)."""
    eigenvalues, eigenvectors = np.linalg.eigh(shape_matrix)
    semi_axes = 1.0 / np.sqrt(eigenvalues)
    return (
        float(semi_axes[0]),
        float(semi_axes[1]),
        float(math.atan2(eigenvectors[1, 0], eigenvectors[0, 0])),
    )


def scene_markers(
    aircraft: list[AircraftSnapshot], cells: list[StormCell], seconds: float, frame_id: str
) -> MarkerArray:
    """Aircraft as arrows with callsigns, storm cells as flat cylinders (ellipses)."""
    stamp = header(seconds, frame_id)
    markers = [Marker(header=stamp, action=Marker.DELETEALL)]
    for index, snapshot in enumerate(aircraft):
        pose = Pose(
            position=Point(x=snapshot.position[0], y=snapshot.position[1], z=snapshot.position[2]),
            orientation=yaw_quaternion(snapshot.heading),
        )
        colour = (
            AIRCRAFT_COLOURS.get(FlightMode(snapshot.flight_mode), EN_ROUTE_COLOUR)
            if snapshot.flight_mode in {int(m) for m in FlightMode}
            else EN_ROUTE_COLOUR
        )
        markers.append(
            Marker(
                header=stamp,
                ns="aircraft",
                id=index,
                type=Marker.ARROW,
                action=Marker.ADD,
                pose=pose,
                scale=Vector3(x=4000.0, y=1200.0, z=1200.0),
                color=colour,
            )
        )
        label_pose = Pose(
            position=Point(
                x=snapshot.position[0], y=snapshot.position[1] + 2500.0, z=snapshot.position[2]
            )
        )
        markers.append(
            Marker(
                header=stamp,
                ns="callsigns",
                id=index,
                type=Marker.TEXT_VIEW_FACING,
                action=Marker.ADD,
                pose=label_pose,
                scale=Vector3(x=0.0, y=0.0, z=2000.0),
                color=ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0),
                text=snapshot.callsign,
            )
        )
    for index, cell in enumerate(cells):
        a, b, orientation = ellipse_axes(cell.shape_matrix)
        pose = Pose(
            position=Point(
                x=float(cell.center[0]), y=float(cell.center[1]), z=float(cell.altitude)
            ),
            orientation=yaw_quaternion(orientation),
        )
        height = 2 * cell.vertical_semi_axis if cell.vertical_semi_axis > 0 else 500.0
        markers.append(
            Marker(
                header=stamp,
                ns="storm_truth",
                id=index,
                type=Marker.CYLINDER,
                action=Marker.ADD,
                pose=pose,
                scale=Vector3(x=2 * a, y=2 * b, z=height),
                color=STORM_COLOUR,
            )
        )
        r = cell.protected_radius
        markers.append(
            Marker(
                header=stamp,
                ns="storm_protected",
                id=index,
                type=Marker.CYLINDER,
                action=Marker.ADD,
                pose=pose,
                scale=Vector3(x=2 * (a + r), y=2 * (b + r), z=height * 0.5),
                color=PROTECTED_COLOUR,
            )
        )
    return MarkerArray(markers=markers)
