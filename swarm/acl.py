"""No communication, enforced by the transport: a Zenoh router with access control (default
deny) and per-run user/password authentication (docs/access-control.md). The router is the
physics server's own session (`router.json5`), or with `--router` a separate router process
that the server joins as the client `server`. Every key comes from `swarm.keys`.

Rights, least privilege (each user only what its role needs):
- server (the physics server): put every robot's sensors and the world state; subscribe to and
  receive every robot's command and telemetry, the leader topic and the operator topic; answer
  queries for the world's description;
- monitor (recorders, the launcher's status line, `swarm view`): subscribe to and receive every
  key of the world, and query the world's description; it puts nothing;
- leader: put to the leader topic only;
- operator: put to the operator topic only (e.g. reset a stopped robot);
- robot<i> (an agent): subscribe to its own sensors only, put its own command and its own
  telemetry only (its estimates, for the record: the server and monitors read it, no agent).
Every user that puts also learns of the subscribers matching its keys (egress
`declare_subscriber`), so its publishers' `matching_status` works. Nobody but the server may put
sensors. Clients connect in client mode with scouting off, so they cannot link to each other past
the router. Denials are silent.
"""

from __future__ import annotations

import json
import os
import secrets
from pathlib import Path
from typing import Any

from swarm import keys

ROLES = ("server", "monitor", "leader", "operator")  # the users besides robot0 ... robot<n-1>


def _rule(rid: str, flows: list[str], messages: list[str], key_exprs: list[str]) -> dict[str, Any]:
    return {"id": rid, "permission": "allow", "flows": flows, "messages": messages, "key_exprs": key_exprs}


def _publish(rid: str, key_exprs: list[str]) -> list[dict[str, Any]]:
    """Put on `key_exprs`, and learn of the subscribers that match them (matching_status)."""
    return [
        _rule(f"{rid}_put", ["ingress"], ["put"], key_exprs),
        _rule(f"{rid}_matching", ["egress"], ["declare_subscriber"], key_exprs),
    ]


def _subscribe(rid: str, key_exprs: list[str]) -> list[dict[str, Any]]:
    """Declare subscribers on `key_exprs` (ingress) and receive their samples (egress puts)."""
    return [
        _rule(f"{rid}_subscribe", ["ingress"], ["declare_subscriber"], key_exprs),
        _rule(f"{rid}_receive", ["egress"], ["put"], key_exprs),
    ]


def _answer(rid: str, key_exprs: list[str]) -> list[dict[str, Any]]:
    """Declare a queryable on `key_exprs`, be sent the queries and send the replies."""
    return [
        _rule(f"{rid}_queryable", ["ingress"], ["declare_queryable"], key_exprs),
        _rule(f"{rid}_queried", ["egress"], ["query"], key_exprs),
        _rule(f"{rid}_reply", ["ingress"], ["reply"], key_exprs),
    ]


def _ask(rid: str, key_exprs: list[str]) -> list[dict[str, Any]]:
    """Query `key_exprs` and be sent the replies."""
    return [
        _rule(f"{rid}_query", ["ingress"], ["query"], key_exprs),
        _rule(f"{rid}_answered", ["egress"], ["reply"], key_exprs),
    ]


def access_control(world: str, n: int) -> dict[str, Any]:
    everything, leader, operator = keys.everything(world), keys.leader_wrench(world), keys.operator(world)
    description = keys.world_description(world)
    sensors = [keys.sensors(world, i) for i in range(n)]
    commands = [keys.cmd(world, i) for i in range(n)]
    telemetry = [keys.telemetry(world, i) for i in range(n)]
    grants: dict[str, list[dict[str, Any]]] = {
        # the server learns of every subscriber under the world (a monitor's wildcard one
        # included), so its sensor and world-state publishers reach them; it receives no more
        # than the commands, the leader's and the operator's messages
        "server": [
            _rule("server_put", ["ingress"], ["put"], [*sensors, keys.world_state(world)]),
            _rule("server_matching", ["egress"], ["declare_subscriber"], [everything]),
            *_subscribe("server", [*commands, *telemetry, leader, operator]),
            *_answer("server", [description]),
        ],
        "monitor": [*_subscribe("monitor", [everything]), *_ask("monitor", [description])],
        "leader": _publish("leader", [leader]),
        "operator": _publish("operator", [operator]),
    }
    for i in range(n):
        grants[f"robot{i}"] = [
            *_subscribe(f"r{i}", [sensors[i]]),
            _rule(f"r{i}_command", ["ingress"], ["put"], [commands[i], telemetry[i]]),
            _rule(f"r{i}_matching", ["egress"], ["declare_subscriber"], [commands[i], telemetry[i]]),
        ]
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [r for own in grants.values() for r in own],
        "subjects": [{"id": user, "usernames": [user]} for user in grants],
        "policies": [
            {"id": user, "rules": [r["id"] for r in own], "subjects": [user]} for user, own in grants.items()
        ],
    }


def _quiet() -> dict[str, Any]:
    return {"multicast": {"enabled": False}, "gossip": {"enabled": False}}


def write_configs(
    folder: Path, world: str, n: int, endpoint: str, listen: str | None = None, agents: str | None = None
) -> dict[str, Path]:
    """Fresh credentials and every config of a run, in `folder` (the run's zenoh/ folder).
    Clients connect to `endpoint`, the robots to `agents` (default: `endpoint`; e.g. a relay that
    delays their link); the router listens on `listen` (default: `endpoint`), e.g.
    tcp/0.0.0.0:PORT when clients on other hosts connect to tcp/HOST:PORT."""
    folder.mkdir(parents=True, exist_ok=True)
    users = [*ROLES, *(f"robot{i}" for i in range(n))]
    passwords = {u: secrets.token_urlsafe(18) for u in users}
    dictionary = folder / "users.txt"
    dictionary.write_text("".join(f"{u}:{p}\n" for u, p in passwords.items()))
    os.chmod(dictionary, 0o600)
    paths = {}
    router = {
        "mode": "router",
        "listen": {"endpoints": [listen or endpoint]},
        "scouting": _quiet(),
        "transport": {"auth": {"usrpwd": {"dictionary_file": str(dictionary.resolve())}}},
        "access_control": access_control(world, n),
    }
    paths["router"] = folder / "router.json5"
    paths["router"].write_text(json.dumps(router, indent=2))
    for u in users:
        to = agents if agents is not None and u not in ROLES else endpoint
        client = {
            "mode": "client",
            "connect": {"endpoints": [to], "timeout_ms": 20000, "exit_on_failure": True},
            "scouting": _quiet(),
            "transport": {"auth": {"usrpwd": {"user": u, "password": passwords[u]}}},
        }
        paths[u] = folder / f"{u}.json5"
        paths[u].write_text(json.dumps(client, indent=2))
        os.chmod(paths[u], 0o600)
    return paths
