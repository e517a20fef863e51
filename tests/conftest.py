"""Test-session isolation: every pytest session gets its own DDS domain, kept on loopback.

Set before rclpy is imported anywhere, so every node started in-process or as a
subprocess (which inherits the environment) joins this session's domain only.
"""

from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
if "ATM_TEST_DOMAIN_ID" in os.environ:
    os.environ["ROS_DOMAIN_ID"] = os.environ["ATM_TEST_DOMAIN_ID"]
else:
    # Domain ids 1-100 are valid on Linux with the default port mapping.
    os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def small_probe():
    """The reduced conflict-probe table (``ProbeParameters().small()``), solved once per
    session."""
    from atm_reach.models.probe import ProbeLookup, ProbeParameters, solve_probe

    parameters = ProbeParameters().small()
    solution = solve_probe(parameters, workers=2)
    return ProbeLookup(solution.grid, solution.values, parameters)


@pytest.fixture(scope="session")
def small_probe_table(tmp_path_factory):
    """A file of the reduced conflict-probe table (problem ``probe``), written once per session."""
    from atm_reach.models.probe import ProbeParameters
    from atm_reach.problems import build_table
    from atm_reach.tables import save_table

    path = tmp_path_factory.mktemp("probe") / "probe-small.atmr"
    save_table(build_table("probe", ProbeParameters().small().to_dict()), path)
    return path


TIERS = ("unit", "node", "e2e")


def pytest_collection_modifyitems(config, items):
    """Every test belongs to exactly one tier (``pytestmark = pytest.mark.<tier>`` per module)."""
    untiered = [
        item.nodeid
        for item in items
        if sum(item.get_closest_marker(tier) is not None for tier in TIERS) != 1
    ]
    if untiered:
        raise pytest.UsageError(
            f"tests without exactly one of the markers {', '.join(TIERS)}: "
            + ", ".join(untiered[:10])
        )
