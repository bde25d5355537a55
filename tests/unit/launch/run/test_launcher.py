"""The launcher's placement of a run: where clients connect and where the router listens."""

from __future__ import annotations

from launch.run.launcher import Placement, Swarm, endpoint
from launch.scenarios.scenario import load_scenario
from swarm.errors import LaunchError, SwarmError


def test_the_router_may_listen_apart_from_where_clients_connect(tmp_path):
    scn = load_scenario("hold", robots=1)
    local = Swarm(scn, tmp_path / "s", port=7447)
    assert local.endpoint == local.listen == "tcp/127.0.0.1:7447" and local.where == Placement()
    there = Swarm(
        scn, tmp_path / "s", port=7447, where=Placement("10.0.0.1", "0.0.0.0", ("ip", "netns", "exec", "b"))
    )
    assert (there.endpoint, there.listen) == ("tcp/10.0.0.1:7447", "tcp/0.0.0.0:7447")


def test_a_swarm_is_built_from_its_scenario(tmp_path):
    scn = load_scenario("hold", robots=3)
    s = Swarm(scn, tmp_path / "s", port=7447, acl=False)
    assert s.scenario is scn and s.cfg is scn.config and s.n == 3 and s.world == "default"
    assert s.children() == [] and not (tmp_path / "s").exists()  # nothing starts before start()
    s.stop()  # stopping what never started is harmless


def test_ipv6_endpoints_are_bracketed():
    assert endpoint("::1", 7447) == "tcp/[::1]:7447"
    assert endpoint("10.0.0.1", 1) == "tcp/10.0.0.1:1"


def test_launch_errors_live_in_swarm_errors():
    assert issubclass(LaunchError, SwarmError) and issubclass(LaunchError, RuntimeError)
