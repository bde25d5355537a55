"""No communication, enforced by the transport: a Zenoh router with access control (default
deny) and per-run user/password authentication (docs/access-control.md). Every key comes from
`swarm.keys`.

Rights:
- robot<i> (an agent): subscribe to its own sensors only, put its own command only;
- server and monitor (recorders, the launcher): everything under the world's keys;
- leader: put to the leader topic only.
Nobody but the server may put sensors. Robots connect in client mode with scouting off, so they
cannot link to each other past the router. Denials are silent.
"""

from __future__ import annotations

import json
import os
import secrets
from pathlib import Path
from typing import Any

from swarm import keys

ALL = ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable"]


def _rule(rid: str, flows: list[str], messages: list[str], key_exprs: list[str]) -> dict[str, Any]:
    return {"id": rid, "permission": "allow", "flows": flows, "messages": messages, "key_exprs": key_exprs}


def access_control(world: str, n: int) -> dict[str, Any]:
    leader = keys.leader_wrench(world)
    rules = [
        _rule("everything", ["ingress", "egress"], ALL, [keys.everything(world)]),
        _rule("leader_put", ["ingress"], ["put"], [leader]),
        _rule("leader_matching", ["egress"], ["declare_subscriber"], [leader]),
    ]
    subjects = [{"id": "full", "usernames": ["server", "monitor"]}, {"id": "leader", "usernames": ["leader"]}]
    policies = [
        {"id": "full", "rules": ["everything"], "subjects": ["full"]},
        {"id": "leader", "rules": ["leader_put", "leader_matching"], "subjects": ["leader"]},
    ]
    for i in range(n):
        sensors, cmd = keys.sensors(world, i), keys.cmd(world, i)
        own = [
            _rule(f"r{i}_subscribe", ["ingress"], ["declare_subscriber"], [sensors]),
            _rule(f"r{i}_receive", ["egress"], ["put"], [sensors]),
            _rule(f"r{i}_command", ["ingress"], ["put"], [cmd]),
            _rule(f"r{i}_matching", ["egress"], ["declare_subscriber"], [cmd]),
        ]
        rules += own
        subjects.append({"id": f"robot{i}", "usernames": [f"robot{i}"]})
        policies.append({"id": f"robot{i}", "rules": [r["id"] for r in own], "subjects": [f"robot{i}"]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _quiet() -> dict[str, Any]:
    return {"multicast": {"enabled": False}, "gossip": {"enabled": False}}


def write_configs(
    folder: Path, world: str, n: int, endpoint: str, listen: str | None = None
) -> dict[str, Path]:
    """Fresh credentials and every config of a run, in `folder` (the run's zenoh/ folder).
    Clients connect to `endpoint`; the router listens on `listen` (default: `endpoint`), e.g.
    tcp/0.0.0.0:PORT when clients on other hosts connect to tcp/HOST:PORT."""
    folder.mkdir(parents=True, exist_ok=True)
    users = ["server", "monitor", "leader"] + [f"robot{i}" for i in range(n)]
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
        client = {
            "mode": "client",
            "connect": {"endpoints": [endpoint], "timeout_ms": 20000, "exit_on_failure": True},
            "scouting": _quiet(),
            "transport": {"auth": {"usrpwd": {"user": u, "password": passwords[u]}}},
        }
        paths[u] = folder / f"{u}.json5"
        paths[u].write_text(json.dumps(client, indent=2))
        os.chmod(paths[u], 0o600)
    return paths
