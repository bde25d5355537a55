"""What the launcher hands out before a run: each agent's own configuration, and the leader
script as wire messages. Agents get only their own entry; the world's layout stays here."""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np

from swarm import protocol
from swarm.config import load_mass


def agent_configs(cfg: dict, world) -> list[dict]:
    """Per-agent config: the scenario's [agent] table plus this robot's configured load share.

    Unless `agent.share_mass` is set, each robot believes it carries mass/N; its share's centre
    of mass is the load CoM relative to the centroid of the grasps, in its TCP frame. That puts a
    symmetric team's shares at the grasp points (NOTES §2, "modelling the share") and a single
    robot's at the true CoM.
    """
    n = world.layout.n
    hands = world.hand_poses()
    centroid = hands[:, :3].mean(axis=0)
    com_world = world.load_com()
    team = dict(cfg["agent"], mobile=bool(cfg["robot"]["mobile"]))
    if team["share"] != "auto":  # known: the true share; estimate: the agent's own estimate
        team["estimation"] = "none" if team["share"] == "known" else "share"
    out = []
    R = np.empty(9)
    for i in range(n):
        a = dict(team)
        if a["share_mass"] < 0:
            a["share_mass"] = load_mass(cfg) / n
            mujoco.mju_quat2Mat(R, hands[i, 3:])
            a["share_com"] = [float(x) for x in R.reshape(3, 3).T @ (com_world - centroid)]
        out.append({"id": i, "world": cfg["scenario"]["world"], "agent": a})
    return out


def write_agent_configs(cfg: dict, folder: Path) -> dict[int, Path]:
    """Each agent's own file, `folder/agent<i>.json`, as `swarm agent --config` reads it."""
    from physics_server.simulation import build_world
    folder.mkdir(parents=True, exist_ok=True)
    paths = {}
    for c in agent_configs(cfg, build_world(cfg)):
        paths[c["id"]] = folder / f"agent{c['id']}.json"
        paths[c["id"]].write_text(json.dumps(c, indent=2))
    return paths


def script_messages(cfg: dict) -> list[bytes]:
    """The scenario's `[[leader.script]]` events as leader messages scheduled in sim time. An
    event with `per_robot = true` gives its force and torque per robot: they are multiplied by
    the team size, so every robot feels about the same at any `--robots`."""
    msgs = []
    for ev in cfg["leader"]["script"]:
        scale = cfg["robots"]["count"] if ev.get("per_robot", False) else 1  # a team-sized push
        msgs.append(protocol.encode_leader(
            kind=ev.get("action", "push"), force=np.multiply(ev.get("force", [0, 0, 0]), scale),
            torque=np.multiply(ev.get("torque", [0, 0, 0]), scale), point=ev.get("at", [0, 0, 0]),
            frame=ev.get("frame", "world"), duration=ev.get("duration", math.inf),
            ramp=ev.get("ramp", 0.05), start=float(ev["t"]), wobble=ev.get("wobble", [0, 0, 0]),
            wobble_period=ev.get("wobble_period", 4.0),
            until_angle=math.radians(ev.get("until_angle_deg", 0.0))))
    return msgs
