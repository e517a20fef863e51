"""The reach-avoid node's tables: each node alone on the graph, started as ROS would.

* A corrupted conflict-probe file is refused (NO_TABLE, the node keeps running); a missing
  one is built from ``conflict_problem`` (a probe problem) and served.
* A table is accepted only for the role it is loaded into: a valid table of another kind
  (the thesis's game table, Example 3.2) given as ``conflict_table`` is refused with
  NO_TABLE, and so is a conflict probe given as ``game_table``; the game table given as
  ``game_table`` is served to queries as table ``game``.
* A forecast makes the node build a weather table in the background.
"""

from __future__ import annotations

import math

import pytest
from ros_helpers import Listener, NodeProcess, call_service

from atm_msgs.srv import QueryPolicy
from atm_reach.models.probe import ProbeParameters
from atm_reach.problems import PROBLEMS
from atm_reach.tables import load_table, save_table

pytestmark = pytest.mark.node

# [m/s] inside the probe tables' speeds (400-500 kt small, 250-520 kt full)
SPEED = 450 * 1852.0 / 3600.0
#: Head-on, 80 km apart, 1 km offset: the straight-line miss (1 km) is far inside Rc = 5 nmi.
HEAD_ON = dict(
    relative_x=80_000.0,
    relative_y=1000.0,
    relative_heading=math.pi,
    own_speed=SPEED,
    intruder_speed=SPEED,
)
#: Head-on with a 20 km offset: more than twice Rc from the other's track, never close.
CLEAR = dict(HEAD_ON, relative_y=20_000.0)


def call(client, **fields) -> QueryPolicy.Response:
    return call_service(client, QueryPolicy.Request(**fields))


@pytest.fixture(scope="module")
def game_table(tmp_path_factory):
    """The thesis's Model 1 on its reduced grid (``conflict-small``), a valid table of another
    kind."""
    problem = PROBLEMS["conflict-small"]
    path = tmp_path_factory.mktemp("game") / "conflict-small.atmr"
    save_table(problem.build(problem.defaults, None), path)
    return path


@pytest.fixture(scope="module")
def example_table(tmp_path_factory):
    problem = PROBLEMS["example32"]
    path = tmp_path_factory.mktemp("example32") / "example32.atmr"
    save_table(problem.build(problem.defaults, None), path)
    return path


def start(parameters: dict, log) -> NodeProcess:
    return NodeProcess("atm_reach", "reach_avoid", {"weather_rebuild": False, **parameters}, log)


def test_corrupted_table_is_refused_and_missing_one_is_built(small_probe_table, tmp_path):
    """A flipped byte makes the node serve NO_TABLE (and keep running); a missing file is built and
    served.

    The build is the full ``probe`` problem (the node builds a problem's defaults): about
    30-60 s on two shared cores.
    """
    corrupted = tmp_path / "corrupted.atmr"
    data = bytearray(small_probe_table.read_bytes())
    data[len(data) // 2] ^= 0xFF
    corrupted.write_bytes(bytes(data))
    built = tmp_path / "built" / "probe.atmr"
    listener = Listener("reach_table_listener")
    processes = [start({"conflict_table": str(corrupted)}, tmp_path / "corrupted.log")]
    try:
        client = listener.node.create_client(QueryPolicy, "/reach/query_policy")
        assert client.wait_for_service(timeout_sec=30.0)
        answer = call(client, **HEAD_ON)
        assert answer.status == QueryPolicy.Response.NO_TABLE and math.isnan(answer.probability)
        processes[0].wait_for_output("conflict table refused", 10.0)
        assert processes[0].running()
        assert processes[0].stop() == 0
        processes.append(
            start(
                {"conflict_table": str(built), "conflict_problem": "probe"}, tmp_path / "built.log"
            )
        )
        assert client.wait_for_service(timeout_sec=30.0)
        processes[1].wait_for_output("building 'probe'", 30.0)
        listener.wait_for(
            lambda: call(client, **HEAD_ON).status == QueryPolicy.Response.OK,
            240,
            "the built table to be served",
        )
        head_on, clear = call(client, **HEAD_ON), call(client, **CLEAR)
        assert head_on.probability > 0.9 and head_on.heading_change != 0.0
        assert clear.probability < 1e-6 and clear.heading_change == 0.0
        # the file written is a complete, verified table of that problem
        table = load_table(built)
        assert table.problem == "probe" and head_on.table_id == table.content_hash[:16]
        assert table.parameters["speed_range"] == pytest.approx(
            list(ProbeParameters().speed_range)
        )
    finally:
        codes = [p.stop() for p in processes]
        listener.close()
    assert codes == [0, 0]


def test_missing_table_of_a_problem_that_is_not_a_probe_is_not_built(tmp_path):
    """conflict_problem must name a probe problem: the node says so and serves NO_TABLE, building
    nothing."""
    missing = tmp_path / "missing.atmr"
    listener = Listener("reach_table_problem_listener")
    process = start(
        {"conflict_table": str(missing), "conflict_problem": "conflict-small"},
        tmp_path / "problem.log",
    )
    try:
        client = listener.node.create_client(QueryPolicy, "/reach/query_policy")
        assert client.wait_for_service(timeout_sec=30.0)
        process.wait_for_output("is not a probe problem", 10.0)
        assert call(client, **HEAD_ON).status == QueryPolicy.Response.NO_TABLE
        assert process.running() and not missing.exists()
    finally:
        code = process.stop()
        listener.close()
    assert code == 0


def test_a_table_is_accepted_only_for_the_role_it_is_loaded_into(
    small_probe_table, game_table, example_table, tmp_path
):
    """Game table or Example 3.2 as the conflict probe: NO_TABLE; a probe as the game table:
    refused;
    each in its own role: served, the answer naming the file's content hash."""
    listener = Listener("reach_table_roles_listener")
    processes = []
    try:
        client = listener.node.create_client(QueryPolicy, "/reach/query_policy")
        for index, (wrong, kind) in enumerate(
            ((game_table, "conflict-small"), (example_table, "example32"))
        ):
            processes.append(
                start(
                    {"conflict_table": str(wrong), "game_table": str(small_probe_table)},
                    tmp_path / f"wrong_{index}.log",
                )
            )
            assert client.wait_for_service(timeout_sec=30.0)
            processes[-1].wait_for_output("game table refused", 15.0)
            output = processes[-1].output()
            assert (
                "conflict table refused" in output
                and f"a '{kind}' table, not a conflict probe" in output
            )
            assert "a 'probe' table, not a pairwise conflict game" in output
            for table in ("conflict", "game"):
                answer = call(client, table=table, **HEAD_ON)
                assert answer.status == QueryPolicy.Response.NO_TABLE, (
                    table,
                    answer.status_message,
                )
            assert processes[-1].running()
            assert processes[-1].stop() == 0
        processes.append(
            start(
                {"conflict_table": str(small_probe_table), "game_table": str(game_table)},
                tmp_path / "right.log",
            )
        )
        assert client.wait_for_service(timeout_sec=30.0)
        listener.wait_for(
            lambda: (
                call(
                    client,
                    table="game",
                    relative_x=8000.0,
                    relative_y=0.0,
                    relative_heading=math.pi,
                ).status
                == QueryPolicy.Response.OK
            ),
            30,
            "the game table to be served",
        )
        probe = call(client, **HEAD_ON)
        assert (
            probe.status == QueryPolicy.Response.OK
            and probe.table_id == load_table(small_probe_table).content_hash[:16]
        )
        assert len(probe.action_values) == len(probe.action_heading_changes) > 10
        # Game table: 8 km ahead head-on at 5 km/min (thesis Model 1): 3 km from the 5 km disc,
        # closing
        # at 10 km/min (18 s), more than a turn at 1 rad/min can avoid: a high collision
        # probability.
        game = call(
            client, table="game", relative_x=8000.0, relative_y=0.0, relative_heading=math.pi
        )
        assert game.table_id == load_table(game_table).content_hash[:16] != probe.table_id
        assert game.in_domain and game.probability > 0.5 and not game.action_values
        assert "collision" in game.table_kind
    finally:
        codes = [p.stop() for p in processes]
        listener.close()
    assert codes == [0, 0, 0]


def test_a_policy_table_of_another_problem_is_refused_as_the_game_table(
    small_probe_table, example_table, tmp_path
):
    listener = Listener("reach_table_game_role_listener")
    process = start(
        {"conflict_table": str(small_probe_table), "game_table": str(example_table)},
        tmp_path / "example_game.log",
    )
    try:
        client = listener.node.create_client(QueryPolicy, "/reach/query_policy")
        assert client.wait_for_service(timeout_sec=30.0)
        listener.wait_for(
            lambda: call(client, **HEAD_ON).status == QueryPolicy.Response.OK, 30, "the probe"
        )
        answer = call(client, table="game", relative_x=0.0, relative_y=0.0, relative_heading=0.0)
        assert answer.status == QueryPolicy.Response.NO_TABLE, (
            answer.table_kind,
            answer.status_message,
        )
        assert "game table refused" in process.output()
    finally:
        code = process.stop()
        listener.close()
    assert code == 0


def test_weather_table_rebuilt_for_each_forecast(tmp_path, small_probe_table):
    """A forecast triggers a weather-table build in the background; queries name the forecast it
    belongs to, and a position inside the storm has a lower success probability than one far
    from it."""
    import numpy as np
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from atm_common.conversions import weather_forecast
    from atm_common.weather import StormCell, ellipse_shape_matrix
    from atm_msgs.msg import WeatherForecast

    cell = StormCell(
        cell_id=1,
        center=np.array([-560e3, -200e3]),
        altitude=11000.0,
        shape_matrix=ellipse_shape_matrix((20e3, 7e3), 0.0),
        drift=np.array([0.0, 5.0]),
        diffusion=np.eye(2) * 1e6 / 60.0,
        rotation_bound=math.pi / 6,
        protected_radius=8e3,
    )
    times = 72000.0 + 300.0 * np.arange(7)
    snapshots = [
        [StormCell(**{**cell.__dict__, "center": cell.center + cell.drift * (t - times[0])})]
        for t in times
    ]
    latched = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    listener = Listener("reach_weather_listener")
    publisher = listener.node.create_publisher(WeatherForecast, "/weather/forecast", latched)
    publisher.publish(weather_forecast(times, snapshots, times[0], 7, 300.0, "map"))
    process = NodeProcess(
        "atm_reach",
        "reach_avoid",
        {"conflict_table": str(small_probe_table), "weather_shape": "[81, 41, 24]"},
        tmp_path / "weather.log",
    )
    try:
        client = listener.node.create_client(QueryPolicy, "/reach/query_policy")
        assert client.wait_for_service(timeout_sec=30.0)
        listener.wait_for(
            lambda: (
                call(
                    client,
                    table="weather",
                    relative_x=-640e3,
                    relative_y=-200e3,
                    relative_heading=0.0,
                ).status
                == QueryPolicy.Response.OK
            ),
            90,
            "the weather table",
        )
        far = call(
            client, table="weather", relative_x=-640e3, relative_y=-240e3, relative_heading=0.0
        )
        inside = call(
            client, table="weather", relative_x=-560e3, relative_y=-200e3, relative_heading=0.0
        )
        assert far.table_id.startswith("forecast-7:")
        assert 0.0 <= inside.probability < far.probability <= 1.0
        assert "weather table for forecast 7 built" in process.output()
    finally:
        code = process.stop()
        listener.close()
    assert code == 0
