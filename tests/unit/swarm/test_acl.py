"""The access-control configs of a run: fresh credentials, private files, who may do what."""

from __future__ import annotations

import json

from swarm import keys
from swarm.acl import access_control, write_configs

W = "default"


def _endpoints(path, section):
    return json.loads(path.read_text())[section]["endpoints"]


def test_credentials_are_per_run_and_private(tmp_path):
    a = write_configs(tmp_path / "a", W, 2, "tcp/127.0.0.1:1")
    b = write_configs(tmp_path / "b", W, 2, "tcp/127.0.0.1:1")
    assert a["robot0"].read_text() != b["robot0"].read_text()
    assert (a["robot0"].stat().st_mode & 0o077) == 0
    users = (tmp_path / "a" / "users.txt").read_text().split()
    assert sorted(u.split(":")[0] for u in users) == [
        "leader", "monitor", "operator", "robot0", "robot1", "server"
    ]  # fmt: skip


def test_the_router_may_listen_apart_from_where_clients_connect(tmp_path):
    same = write_configs(tmp_path / "same", "default", 1, "tcp/127.0.0.1:7447")
    assert _endpoints(same["router"], "listen") == ["tcp/127.0.0.1:7447"]
    apart = write_configs(tmp_path / "apart", "default", 1, "tcp/10.0.0.1:7447", "tcp/0.0.0.0:7447")
    assert _endpoints(apart["router"], "listen") == ["tcp/0.0.0.0:7447"]
    assert all(_endpoints(apart[u], "connect") == ["tcp/10.0.0.1:7447"] for u in ("robot0", "leader"))


def test_the_robots_may_connect_elsewhere_than_everyone_else(tmp_path):
    paths = write_configs(tmp_path, W, 2, "tcp/127.0.0.1:7447", agents="tcp/127.0.0.1:9000")  # a relay
    assert all(_endpoints(paths[f"robot{i}"], "connect") == ["tcp/127.0.0.1:9000"] for i in range(2))
    others = ("server", "monitor", "leader", "operator")
    assert all(_endpoints(paths[u], "connect") == ["tcp/127.0.0.1:7447"] for u in others)
    assert _endpoints(paths["router"], "listen") == ["tcp/127.0.0.1:7447"]


def test_each_robot_may_only_subscribe_to_its_sensors_and_put_its_command_and_telemetry():
    acl = access_control(W, 2)
    assert acl["enabled"] and acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    policies = {p["id"]: p for p in acl["policies"]}
    for i in range(2):
        own = [rules[r] for r in policies[f"robot{i}"]["rules"]]
        exprs = {e for r in own for e in r["key_exprs"]}
        assert exprs == {keys.sensors(W, i), keys.cmd(W, i), keys.telemetry(W, i)}
        puts = [r for r in own if r["flows"] == ["ingress"] and r["messages"] == ["put"]]
        assert [r["key_exprs"] for r in puts] == [[keys.cmd(W, i), keys.telemetry(W, i)]]
        subscribed = [r for r in own if r["flows"] == ["ingress"] and r["messages"] == ["declare_subscriber"]]
        assert [r["key_exprs"] for r in subscribed] == [[keys.sensors(W, i)]]  # never a telemetry key
    leader = [rules[r] for r in policies["leader"]["rules"]]
    assert {e for r in leader for e in r["key_exprs"]} == {keys.leader_wrench(W)}
    operator = [rules[r] for r in policies["operator"]["rules"]]
    assert {e for r in operator for e in r["key_exprs"]} == {keys.operator(W)}
    monitor = [rules[r] for r in policies["monitor"]["rules"]]
    assert sorted((r["flows"], r["messages"], r["key_exprs"]) for r in monitor) == [
        (["egress"], ["put"], [keys.everything(W)]),
        (["egress"], ["reply"], [keys.world_description(W)]),
        (["ingress"], ["declare_subscriber"], [keys.everything(W)]),
        (["ingress"], ["query"], [keys.world_description(W)]),
    ]  # a monitor only reads: the world's samples, and the description it asks for
    for user in ("leader", "operator", "robot0", "robot1"):  # nobody else may ask for it
        own = [rules[r] for r in policies[user]["rules"]]
        assert not [r for r in own if "query" in r["messages"] or "reply" in r["messages"]]
    server = [rules[r] for r in policies["server"]["rules"]]
    server_puts = {e for r in server if r["flows"] == ["ingress"] and r["messages"] == ["put"]
                   for e in r["key_exprs"]}  # fmt: skip
    assert server_puts == {keys.sensors(W, 0), keys.sensors(W, 1), keys.world_state(W)}


def test_the_servers_config_is_a_router_and_every_client_a_client(tmp_path):
    """The server opens router.json5 itself (its session is the router); --router's server joins
    a separate one with server.json5, like every other user (swarm.transport.config_mode)."""
    from swarm.transport import config_mode

    paths = write_configs(tmp_path, "w", 2, "tcp/127.0.0.1:7447")
    assert config_mode(paths["router"]) == "router"
    assert {u: config_mode(p) for u, p in paths.items() if u != "router"} == dict.fromkeys(
        [u for u in paths if u != "router"], "client"
    )
