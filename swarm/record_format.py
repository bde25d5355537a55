"""The layout of a run's record, `DIR/record.mcap`: its topics, their fields and their metadata.

The physics server writes it while the run goes on (physics_server/record_writer.py); the
launcher, `swarm export` and `swarm render` read it back (launch/run/record.py). This module is the
one place both sides agree on. See docs/record.md for what each topic is for.

Numeric topics are protobuf messages (their fields: swarm/record_proto.py), one per sample, each
with its sim time `t` (s); the message's log time is the same instant in ns. Records written
before them hold the same fields as JSON messages (schema encoding `jsonschema`); both decode
into the same dicts (launch/run/record.py). Events and the robot descriptions stay JSON. Poses
are [x, y, z, qw, qx, qy, qz] in the world frame (MuJoCo's quaternion order); wrenches are
[force (N), torque (N·m)] in the world frame. Per-robot topics use the robot's index i.

Topics (fields in docs/record.md): /load, /leader, /robot/{i}/state, /internal and /mujoco at
the state rate; /events as they happen; /robot/{i}/agent, the agent's own telemetry at 100 Hz
(wrench: its estimate; beliefs: its load belief's revisions since the last report, rows [t,
mass, CoM (TCP frame)]); /tf, /scene and /robot/{i}/robot_description for Foxglove's 3D panel.

Metadata records: `run` (scenario, seed, robots, mode, world, started), `config` (`json`: the
resolved `SwarmConfig` tables), `versions` (each package), `world` (timestep, hand_mass,
load_half_size, nq, nmocap), and at a clean end `end` (`json`: the server's counters).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from swarm.internal_wrench import decompose
from swarm.messages import Telemetry

RECORD_FILE = "record.mcap"
PROFILE = "force-swarm"
FLUSH_EVERY_S = 0.5  # s of sim time: a chunk closes and reaches the disk at least this often

LOAD = "/load"
LEADER = "/leader"
INTERNAL = "/internal"
MUJOCO = "/mujoco"
EVENTS = "/events"
TF = "/tf"
SCENE = "/scene"

# event kinds
SWITCH, STOP, RESET, GRASP, LEADER_PUSH, END = ("switch", "stop", "reset", "grasp", "leader", "end")
RELEASE = "release"  # a robot lets go of the load (it leaves the team); GRASP: it takes hold
JOIN = "join"  # a robot is asked to join: it sees its handle until its own gripper closes there


def robot_state(i: int) -> str:
    return f"/robot/{i}/state"


def robot_agent(i: int) -> str:
    return f"/robot/{i}/agent"


def robot_description(i: int) -> str:
    return f"/robot/{i}/robot_description"


def frame_prefix(i: int) -> str:
    """Robot i's bodies in the world (MuJoCo names) and its frames in /tf: `r{i}/<link>`."""
    return f"r{i}/"


def _object(title: str, props: dict[str, Any]) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": {"t": {"type": "number"}, **props}}


# the JSON schemas of the JSON topics; the state-rate ones are protobuf (swarm/record_proto.py)
SCHEMAS: dict[str, dict[str, Any]] = {
    "swarm.Event": _object(
        "swarm.Event",
        {
            "kind": {"type": "string"},
            "robot": {"type": "integer"},
            "detail": {"type": "string"},
            "data": {"type": "object"},
        },
    ),
    "swarm.RobotDescription": {
        "title": "swarm.RobotDescription",
        "type": "object",
        "properties": {"data": {"type": "string"}},
    },
}


class Sample(NamedTuple):
    """The ground truth of one state-rate instant, as the server snapshots it (arrays copied).

    N robots; poses [x, y, z, qw, qx, qy, qz]; wrenches [force (N), torque (N·m)]; world frame.
    """

    t: float  # s
    load_pose: np.ndarray  # (7,) the load frame
    load_twist: np.ndarray  # (6,) linear velocity of the frame's origin, angular velocity
    load_com: np.ndarray  # (3,) m
    contact_force: np.ndarray  # (3,) N: what the world's obstacles (the post) apply to the load
    leader_wrench: np.ndarray  # (6,) about the load's CoM
    leader_point: np.ndarray  # (3,) m: where the current push acts (the CoM when none)
    q: np.ndarray  # (N, 7) rad (an arm of n joints: its first n, zeros after)
    dq: np.ndarray  # (N, 7) rad/s
    tau: np.ndarray  # (N, 7) N·m, the torque applied at the last step
    cmd_step: np.ndarray  # (N,) N·m: largest per-tick change of a commanded torque since the last sample
    ft_world: np.ndarray  # (N, 6) the true (noise-free) wrist wrench
    hand_poses: np.ndarray  # (N, 7) each TCP
    base_poses: np.ndarray  # (N, 3) x, y (m), yaw (rad)
    grasped: np.ndarray  # (N,) bool
    stopped: np.ndarray  # (N,) bool
    status: tuple[str, ...]  # (N,) each robot's last reported status
    grasp_wrenches: np.ndarray  # (N, 6) what each grasp applies to the load, moment about its point
    grasp_points: np.ndarray  # (N, 3) m
    load_length: float  # m: the load's characteristic length, which scales moments in the split
    qpos: np.ndarray  # (nq,) MuJoCo's generalized positions
    mocap_pos: np.ndarray  # (nmocap, 3)
    mocap_quat: np.ndarray  # (nmocap, 4)
    joints: tuple[int, ...] = ()  # (N,) each arm's joint count (empty: 7 each)


def sample_messages(s: Sample) -> list[tuple[str, str, dict[str, Any]]]:
    """A sample as (topic, schema name, message) triples: /load, /leader, /internal, /mujoco
    and one /robot/{i}/state per robot. Arrays stay NumPy float arrays (rows of the sample's,
    not copied), so the protobuf encoding (swarm/record_proto.py) takes their bytes as they are.
    The internal wrenches are split off here (swarm/internal_wrench.py), off the spine's tick."""
    t = float(s.t)
    internal = decompose(s.grasp_wrenches, s.grasp_points, s.load_com, s.load_length)["internal"][0]
    load = {"t": t, "pose": s.load_pose, "twist": s.load_twist, "com": s.load_com, "contact": s.contact_force}
    grasps = {
        "t": t,
        "grasp_wrenches": s.grasp_wrenches,
        "grasp_points": s.grasp_points,
        "internal_force": internal[:, :3],
        "internal_moment": internal[:, 3:],
    }
    mujoco = {"t": t, "qpos": s.qpos, "mocap_pos": s.mocap_pos, "mocap_quat": s.mocap_quat}
    out: list[tuple[str, str, dict[str, Any]]] = [
        (LOAD, "swarm.Load", load),
        (LEADER, "swarm.Leader", {"t": t, "wrench": s.leader_wrench, "point": s.leader_point}),
        (INTERNAL, "swarm.Internal", grasps),
        (MUJOCO, "swarm.MujocoState", mujoco),
    ]
    q, dq, tau = s.q, s.dq, s.tau
    step, grasped, stopped = s.cmd_step.tolist(), s.grasped.tolist(), s.stopped.tolist()
    joints = s.joints or (q.shape[1],) * len(q)  # each arm's own joints only
    for i, j in enumerate(joints):
        state = {
            "t": t,
            "q": q[i, :j],
            "dq": dq[i, :j],
            "tau": tau[i, :j],
            "cmd_step": float(step[i]),
            "ft": s.ft_world[i],
            "hand_pose": s.hand_poses[i],
            "base_pose": s.base_poses[i],
            "grasped": bool(grasped[i]),
            "stopped": bool(stopped[i]),
            "status": s.status[i],
        }
        out.append((robot_state(i), "swarm.RobotState", state))
    return out


def agent_logs(messages: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """One agent's logs from its /robot/{i}/agent messages: `wrench` (T×7: t, ŵ) and
    `inertial` (K×5: t, mass, CoM in the TCP frame), as the agent keeps them itself."""
    wrench = [[m["t"], *m["wrench"]] for m in messages if len(m.get("wrench", ()))]
    beliefs = [row for m in messages for row in m.get("beliefs", [])]
    return {
        "wrench": np.array(wrench, dtype=float).reshape(-1, 7),
        "inertial": np.array(beliefs, dtype=float).reshape(-1, 5),
    }


def switches(events: list[dict[str, Any]], robot: int) -> list[dict[str, Any]]:
    """Robot i's context switches from the /events messages, as the agent's own stats list them."""
    return [
        {"t": e["t"], "from": d["source"], "to": d["target"], "cause": d["dimension"], "wrench": d["wrench"]}
        for e in events
        if e["kind"] == SWITCH and e["robot"] == robot and (d := e["data"])
    ]


def trajectory(
    messages: dict[str, list[dict[str, Any]]], n: int, hand_mass: Any, load_half_size: Any
) -> dict[str, np.ndarray]:
    """The run's ground truth as arrays (what the experiments measure), from decoded messages.

    Keys: t (T,), load_pose (T, 7), load_twist (T, 6), load_com (T, 3), contact_force (T, 3) (zero
    in a record from before it was recorded), leader_wrench (T, 6),
    leader_point (T, 3), q, dq, tau (T, N, 7), cmd_step (T, N), ft_world (T, N, 6), hand_poses
    (T, N, 7), base_poses (T, N, 3), grasped, stopped (T, N), grasp_wrenches (T, N, 6),
    grasp_points (T, N, 3), internal_force, internal_moment (T, N, 3), qpos (T, nq), and the
    constants hand_mass (T, N) (what each wrist sensor carries besides the load: `hand_mass` one
    for all, or one per robot) and load_half_size (T, 3) (the `world` metadata). An arm of fewer
    than 7 joints has zeros after its own in q, dq and tau. Samples are cut to the length every
    topic has (a record cut short may end mid-sample)."""
    load, leader = messages.get(LOAD, []), messages.get(LEADER, [])
    internal, mj = messages.get(INTERNAL, []), messages.get(MUJOCO, [])
    robots = [messages.get(robot_state(i), []) for i in range(n)]
    T = min([len(load), len(leader), len(internal), len(mj), *(len(r) for r in robots)])

    def field(msgs: list[dict[str, Any]], key: str) -> np.ndarray:
        return np.array([m[key] for m in msgs[:T]], dtype=float)

    def per_robot(key: str) -> np.ndarray:
        a = np.array([[r[k][key] for r in robots] for k in range(T)], dtype=float)
        return a.reshape(T, n, *a.shape[2:]) if T else np.zeros((0, n))

    def joints(key: str) -> np.ndarray:  # (T, N, 7), an arm with fewer joints padded with zeros
        out = np.zeros((T, n, 7))
        for i, r in enumerate(robots):
            rows = [m[key] for m in r[:T]]
            if rows:
                out[:, i, : len(rows[0])] = rows
        return out

    def per_grasp(key: str, width: int) -> np.ndarray:
        return np.array([m[key] for m in internal[:T]], dtype=float).reshape(T, n, width)

    out = {
        "t": field(load, "t"),
        "load_pose": field(load, "pose"),
        "load_twist": field(load, "twist"),
        "load_com": field(load, "com"),
        "contact_force": np.array([m.get("contact", (0.0,) * 3) for m in load[:T]], float).reshape(T, 3),
        "leader_wrench": field(leader, "wrench"),
        "leader_point": field(leader, "point"),
        "q": joints("q"),
        "dq": joints("dq"),
        "tau": joints("tau"),
        "cmd_step": per_robot("cmd_step"),
        "ft_world": per_robot("ft"),
        "hand_poses": per_robot("hand_pose"),
        "base_poses": per_robot("base_pose"),
        "grasped": per_robot("grasped"),
        "stopped": per_robot("stopped"),
        "grasp_wrenches": per_grasp("grasp_wrenches", 6),
        "grasp_points": per_grasp("grasp_points", 3),
        "internal_force": per_grasp("internal_force", 3),
        "internal_moment": per_grasp("internal_moment", 3),
        "qpos": field(mj, "qpos"),
    }
    out["hand_mass"] = np.tile(np.broadcast_to(np.asarray(hand_mass, dtype=float), (n,)), (T, 1))
    out["load_half_size"] = np.tile(np.asarray(load_half_size, dtype=float), (T, 1))
    return out


class Event(NamedTuple):
    """Something that happened at one instant: a grasp, a stop, a reset, a leader push, a context
    switch (from an agent's own telemetry), the end of the run."""

    t: float  # s of sim time
    kind: str  # one of the event kinds above
    robot: int  # −1: the world, the leader or the server
    detail: str  # one line for a person
    data: dict[str, Any] | None = None  # kind-specific fields


def event_message(e: Event) -> dict[str, Any]:
    return {"t": float(e.t), "kind": e.kind, "robot": int(e.robot), "detail": e.detail, "data": e.data or {}}


class MemorySink:
    """A record kept in memory, as decoded messages (in-process runs and tests): the same
    messages a record file holds, so `trajectory(sink.messages, ...)` reads both alike."""

    def __init__(self) -> None:
        self.messages: dict[str, list[dict[str, Any]]] = {}

    def agent_log(self, i: int, t: float, msg: dict[str, Any]) -> None:
        self.messages.setdefault(robot_agent(i), []).append({"t": t} | msg)

    def sample(self, s: Sample) -> None:
        for topic, _, msg in sample_messages(s):
            self.messages.setdefault(topic, []).append(msg)

    def event(self, e: Event) -> None:
        self.messages.setdefault(EVENTS, []).append(event_message(e))


def agent_report(i: int, report: Telemetry) -> tuple[dict[str, Any], list[Event]]:
    """Robot i's telemetry as its /robot/{i}/agent message (without `t`) and its switches as
    events."""
    msg: dict[str, Any] = {}
    if report.wrench is not None:
        msg["wrench"] = report.wrench
    if len(report.beliefs):
        msg["beliefs"] = report.beliefs
    events = [
        Event(
            s.t,
            SWITCH,
            i,
            f"robot {i}: context {s.source} -> {s.target} ({s.cause} {s.wrench:+.2f} held past t_th)",
            {"source": s.source, "target": s.target, "dimension": s.cause, "wrench": s.wrench},
        )
        for s in report.switches
    ]
    return msg, events
