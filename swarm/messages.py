"""The wire messages' records, as a receiver gets them and a sender names them (their codecs:
swarm/protocol.py), and the values their fields may take."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

AGENT_STATUSES = ("ok", "starting", "fault", "stopping")
LEADER_FRAMES = ("world", "load")
LEADER_KINDS = ("push", "release")
OPERATOR_ACTIONS = ("reset", "release", "grasp")
JOINTS = 7  # the joint arrays' length by default (a Panda's); an arm's own is n (swarm/arms.py)
TELEMETRY_MAX_ROWS = 16  # belief revisions or switches per message (10 ticks): more are refused


class SensorReading(NamedTuple):
    """One robot's local readings at tick `seq` (server → agent i)."""

    seq: int  # tick
    t: float  # s of sim time
    grasp: bool  # the robot's own gripper is closed on the load
    heading: float  # rad: the base's yaw in the shared reference frame (compass)
    q: np.ndarray  # (n,) rad, its own arm's n joints
    dq: np.ndarray  # (n,) rad/s
    tau: np.ndarray  # (n,) N·m: joint torque sensors
    ft: np.ndarray  # (6,) wrist [force N, torque N·m], sensor frame
    gravity: np.ndarray  # (3,) unit gravity direction, base frame
    base: np.ndarray  # (6,) odometry [x, y, yaw] since the start, [vx, vy, ω] own frame
    # while the robot is asked to join the team and its grasp is open: where it sees its own
    # handle on the load, the pose its TCP takes to grasp (7: position m, quaternion wxyz, base
    # frame), as a hand camera would; None otherwise
    handle: np.ndarray | None = None


GRIPS = ("open", "close")  # what an agent may command its own gripper to do


class Command(NamedTuple):
    """Robot i's answer to tick `seq` (agent i → server)."""

    seq: int
    tau: np.ndarray  # (n,) N·m, its own arm's n joints
    status: str  # one of AGENT_STATUSES
    base: np.ndarray | None  # (3,) [vx, vy, ω] base velocity setpoint (m/s, rad/s), own frame
    grip: str | None = None  # its own gripper: "close" on its handle, "open"; None: as it is


class LeaderPush(NamedTuple):
    """A leader's push or release (leader → server); see `encode_leader`."""

    action: str  # "push" or "release"
    force: np.ndarray  # (3,) N
    torque: np.ndarray  # (3,) N·m
    point: np.ndarray  # (3,) m: application point on the load, load frame
    frame: str  # "world" or "load": the frame of force and torque
    duration: float  # s from onset to the release ramp (inf: until released)
    ramp: float  # s
    start: float  # s of sim time (negative: as soon as received)
    wobble: np.ndarray  # (3,) N: slowly varying force amplitudes
    wobble_period: float  # s
    until_angle: float  # rad: end once the load turned this far (0: never)
    queued: bool = False  # begin when what is scheduled ends, instead of replacing it now


class OperatorCommand(NamedTuple):
    """An operator's command to the server (operator → server)."""

    action: str  # one of OPERATOR_ACTIONS: "reset" unlatches a stopped robot; "release" opens
    # its grasp (it leaves the team); "grasp" closes it again (it joins), if its hand is there
    robot: int  # the robot it concerns


class WorldState(NamedTuple):
    """Ground truth for monitors (server → monitors)."""

    seq: int
    t: float
    n: int
    load_pose: np.ndarray  # (7,) [position m, quaternion wxyz], world
    load_twist: np.ndarray  # (6,) [linear m/s, angular rad/s], world
    leader_wrench: np.ndarray  # (6,) applied [force, torque about the CoM], world
    hand_poses: np.ndarray  # (n, 7)
    answering: int  # robots that answered recently
    stopped: tuple[int, ...] = ()  # the robots in a safe stop
    contexts: tuple[int, ...] = ()  # each robot's context as it last reported it (−1: not yet)
    # the whole MuJoCo world, for a viewer that mirrors it (launch/viz/view.py): (nq,) joint
    # positions, (nmocap, 3) and (nmocap, 4) mocap poses, and where the leader pushes (3,), world
    qpos: np.ndarray = np.zeros(0)
    mocap_pos: np.ndarray = np.zeros((0, 3))
    mocap_quat: np.ndarray = np.zeros((0, 4))
    leader_point: np.ndarray = np.zeros(3)


WORLD_MAX_QPOS = 4096  # joint positions a world state may carry (16 robots on bases: about 200)
WORLD_MAX_MOCAP = 256  # mocap bodies


class Switch(NamedTuple):
    """A context switch as an agent reports it (agents/context_switch.py)."""

    t: float  # s
    source: int  # the context it left
    target: int  # the context it entered
    cause: str  # the dimension whose wrench was held past the threshold
    wrench: float  # that wrench's value


class Telemetry(NamedTuple):
    """What an agent reports about itself at 100 Hz: its wrench estimate (None before it has
    one), its load-belief revisions since the last report (K×5: t, mass, CoM in the TCP frame)
    and its context switches since the last report."""

    seq: int
    t: float
    wrench: np.ndarray | None  # (6,)
    beliefs: np.ndarray  # (K, 5)
    switches: tuple[Switch, ...]
