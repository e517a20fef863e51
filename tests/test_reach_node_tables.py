"""The reach-avoid node refuses a corrupted table and builds a missing one (each node alone on the graph)."""

from __future__ import annotations

import math

import pytest
from atm_msgs.srv import QueryPolicy

from atm_reach.problems import PROBLEMS
from atm_reach.tables import save_table
from ros_helpers import Listener, NodeProcess, call_service


def call(client, **fields) -> QueryPolicy.Response:
    return call_service(client, QueryPolicy.Request(**fields))


@pytest.fixture
def small_table(tmp_path):
    problem = PROBLEMS["conflict-small"]
    path = tmp_path / "conflict-small.atmr"
    save_table(problem.build(problem.defaults, None), path)
    return path


def test_corrupted_table_is_refused_and_missing_one_is_built(small_table, tmp_path):
    """A flipped byte makes the node serve NO_TABLE (and keep running); a missing file is built and served."""
    corrupted = tmp_path / "corrupted.atmr"
    data = bytearray(small_table.read_bytes())
    data[len(data) // 2] ^= 0xFF
    corrupted.write_bytes(bytes(data))
    built = tmp_path / "built" / "conflict.atmr"
    listener = Listener("reach_table_listener")
    processes = [
        NodeProcess("atm_reach", "reach_avoid", {"conflict_table": str(corrupted), "weather_rebuild": False},
                    tmp_path / "corrupted.log"),
    ]
    try:
        client = listener.node.create_client(QueryPolicy, "/reach/query_policy")
        assert client.wait_for_service(timeout_sec=30.0)
        answer = call(client, relative_x=8000.0, relative_y=0.0, relative_heading=math.pi)
        assert answer.status == QueryPolicy.Response.NO_TABLE
        assert "conflict table refused" in processes[0].output()
        assert processes[0].running()
        assert processes[0].stop() == 0
        processes.append(NodeProcess("atm_reach", "reach_avoid", {
            "conflict_table": str(built), "conflict_problem": "conflict-small", "weather_rebuild": False},
            tmp_path / "built.log"))
        assert client.wait_for_service(timeout_sec=30.0)
        listener.wait_for(lambda: call(client, relative_x=8000.0, relative_y=0.0,
                                       relative_heading=math.pi).status == QueryPolicy.Response.OK, 60,
                          "the built table to be served")
        assert built.exists()
    finally:
        codes = [p.stop() for p in processes]
        listener.close()
    assert codes == [0, 0]


def test_weather_table_rebuilt_for_each_forecast(tmp_path, small_table):
    """A forecast triggers a weather-table build in the background; queries name the forecast it belongs to,
    and a position inside the storm has a lower success probability than one far from it."""
    import numpy as np
    from atm_msgs.msg import WeatherForecast
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from atm_sim.conversions import weather_forecast
    from atm_sim.weather import StormCell, ellipse_shape_matrix

    cell = StormCell(cell_id=1, center=np.array([-560e3, -200e3]), altitude=11000.0,
                     shape_matrix=ellipse_shape_matrix((20e3, 7e3), 0.0), drift=np.array([0.0, 5.0]),
                     diffusion=np.eye(2) * 1e6 / 60.0, rotation_bound=math.pi / 6, protected_radius=8e3)
    times = 72000.0 + 300.0 * np.arange(7)
    snapshots = [[StormCell(**{**cell.__dict__, "center": cell.center + cell.drift * (t - times[0])})] for t in times]
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    listener = Listener("reach_weather_listener")
    publisher = listener.node.create_publisher(WeatherForecast, "/weather/forecast", latched)
    publisher.publish(weather_forecast(times, snapshots, times[0], 7, 300.0, "map"))
    process = NodeProcess("atm_reach", "reach_avoid", {
        "conflict_table": str(small_table), "weather_shape": "[81, 41, 24]"}, tmp_path / "weather.log")
    try:
        client = listener.node.create_client(QueryPolicy, "/reach/query_policy")
        assert client.wait_for_service(timeout_sec=30.0)
        listener.wait_for(lambda: call(client, table="weather", relative_x=-640e3, relative_y=-200e3,
                                       relative_heading=0.0).status == QueryPolicy.Response.OK, 90,
                          "the weather table")
        far = call(client, table="weather", relative_x=-640e3, relative_y=-240e3, relative_heading=0.0)
        inside = call(client, table="weather", relative_x=-560e3, relative_y=-200e3, relative_heading=0.0)
        assert far.table_id.startswith("forecast-7:")
        assert 0.0 <= inside.probability < far.probability <= 1.0
        assert "weather table for forecast 7 built" in process.output()
    finally:
        code = process.stop()
        listener.close()
    assert code == 0
