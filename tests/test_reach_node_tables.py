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
