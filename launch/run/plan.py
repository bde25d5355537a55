"""What the launcher hands out before a run: each agent's own configuration, and the leader
script as wire messages. Agents get only their own entry; the world's layout stays here."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from launch.scenarios.scenario import Scenario, event_duration, event_ramp, event_wobble_period
from swarm import protocol
from swarm.config import SwarmConfig
from swarm.config_agent import AgentConfig
from swarm.config_course import CourseConfig
from swarm.config_tables import to_table


def agent_configs(cfg: SwarmConfig, world: Any) -> list[tuple[int, AgentConfig]]:
    """Per-agent config: the scenario's [agent] table plus this robot's configured load share.

    Unless `agent.share_mass` is set, each robot believes it carries mass/N; its share's centre
    of mass is the load CoM relative to the centroid of the grasps, in its TCP frame. That puts a
    symmetric team's shares at the grasp points (docs/estimators.md, "modelling the share") and
    a single robot's at the true CoM.
    """
    n = world.layout.n
    hands = world.hand_poses()
    centroid = hands[:, :3].mean(axis=0)
    com_world = world.load_com()
    load = cfg.agent.load
    if load.share != "auto":  # known: the true share; estimate: the agent's own estimate
        load = dataclasses.replace(load, estimation="none" if load.share == "known" else "share")
    # real time answers the newest reading; lockstep every one, in order (agent.sensor_queue)
    queue = 1 if cfg.server.mode == "realtime" else cfg.agent.sensor_queue
    team = dataclasses.replace(
        cfg.agent,
        mobile=cfg.robot.mobile,
        load=load,
        sensor_queue=queue,
        latency_ticks=cfg.server.latency_ticks,
    )
    out = []
    R = np.empty(9)
    for i in range(n):
        a = dataclasses.replace(team, model=world.models[i])  # its own arm, and nothing of the others'
        if load.share_mass < 0:
            mujoco.mju_quat2Mat(R, hands[i, 3:])
            com = tuple(float(x) for x in R.reshape(3, 3).T @ (com_world - centroid))
            a = dataclasses.replace(
                a, load=dataclasses.replace(load, share_mass=cfg.load_mass / n, share_com=com)
            )
        out.append((i, a))
    return out


def agent_courses(cfg: SwarmConfig, world: Any) -> dict[int, CourseConfig]:
    """The course, for the leader robot alone (`team.leader_robot`, when it leads through its
    own arm): the scenario's [course] with where the load's reference point sits in its TCP
    frame, which it knows as the grasp it holds. Empty without a robot leader."""
    i = cfg.team.leader_robot
    if i < 0 or cfg.team.leader != "robot":
        return {}
    hand = world.hand_poses()[i]
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, hand[3:])
    ref = R.reshape(3, 3).T @ (world.load_pose()[:3] - hand[:3])
    return {i: dataclasses.replace(cfg.course, ref_in_tcp=tuple(float(x) for x in ref))}


def write_agent_configs(cfg: SwarmConfig, folder: Path) -> dict[int, Path]:
    """Each agent's own file, `folder/agent<i>.json`, as `swarm agent --config` reads it."""
    from physics_server.build import build_world

    folder.mkdir(parents=True, exist_ok=True)
    paths = {}
    world = build_world(cfg)
    courses = agent_courses(cfg, world)  # the leader's alone: a helper's file holds nothing of it
    for i, a in agent_configs(cfg, world):
        paths[i] = folder / f"agent{i}.json"
        entry: dict[str, Any] = {"id": i, "world": cfg.scenario.world, "agent": to_table(a)}
        if i in courses:
            entry["course"] = to_table(courses[i])
        paths[i].write_text(json.dumps(entry, indent=2))
    return paths


def script_messages(scn: Scenario) -> list[bytes]:
    """The scenario's `[[leader.script]]` events as leader messages scheduled in sim time. An
    event with `per_robot = true` gives its force and torque per robot: they are multiplied by
    the team size, so every robot feels about the same at any `--robots`."""
    msgs = []
    for ev in scn.script:
        scale = scn.robots if ev.get("per_robot", False) else 1  # a team-sized push
        msgs.append(
            protocol.encode_leader(
                kind=ev.get("action", "push"),
                force=np.multiply(ev.get("force", [0, 0, 0]), scale),
                torque=np.multiply(ev.get("torque", [0, 0, 0]), scale),
                point=ev.get("at", [0, 0, 0]),
                frame=ev.get("frame", "world"),
                duration=event_duration(ev),
                ramp=event_ramp(ev),
                start=float(ev["t"]),
                wobble=ev.get("wobble", [0, 0, 0]),
                wobble_period=event_wobble_period(ev),
                until_angle=math.radians(ev.get("until_angle_deg", 0.0)),
            )
        )
    return msgs
