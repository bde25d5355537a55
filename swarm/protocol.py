"""Wire messages: msgpack maps with a schema version; arrays travel as raw little-endian float64.

Decoding is strict. Any problem raises `ProtocolError`, whose `reason` is one of `REASONS`, so a
receiver can count rejections by reason and carry on.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from typing import Any, NamedTuple

import msgpack
import numpy as np
from numpy.typing import ArrayLike

from swarm.config import DEFAULT_RAMP_S, DEFAULT_WOBBLE_PERIOD_S

VERSION = 1
REASONS = ("malformed", "version", "kind", "missing", "type", "length", "nonfinite", "range")
AGENT_STATUSES = ("ok", "starting", "fault", "stopping")
LEADER_FRAMES = ("world", "load")
LEADER_KINDS = ("push", "release")
OPERATOR_ACTIONS = ("reset", "release", "grasp")
_F64 = np.dtype("<f8")


class ProtocolError(ValueError):
    """A message that cannot be accepted; `reason` names the kind of defect."""

    def __init__(self, reason: str, message: str):
        assert reason in REASONS, reason
        super().__init__(message)
        self.reason = reason


def _packb(msg: dict[str, Any]) -> bytes:
    out: bytes = msgpack.packb(msg)
    return out


def pack_array(a: ArrayLike) -> bytes:
    return np.ascontiguousarray(a, dtype=_F64).tobytes()


def _brief(value: Any) -> str:
    """A received value for a rejection message: at most 40 characters, one line. (The builtin
    repr is unbounded, and raises RecursionError on a list nested 1000 deep, a 1 kB message.)"""
    import reprlib  # only ever needed for a rejection

    shown = reprlib.repr(value)  # depth-limited, long strings and containers abridged
    return shown if len(shown) <= 40 else shown[:37] + "..."


def _unpack(msg: Any, kind: str) -> dict[str, Any]:
    if not isinstance(msg, dict):
        raise ProtocolError("malformed", f"{kind}: not a msgpack map")
    if msg.get("v") != VERSION:
        raise ProtocolError("version", f"{kind}: unsupported schema version {_brief(msg.get('v'))}")
    if msg.get("kind") != kind:
        raise ProtocolError("kind", f"expected a {kind} message, got {_brief(msg.get('kind'))}")
    return msg


def _loads(payload: bytes, kind: str) -> dict[str, Any]:
    try:
        msg = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise ProtocolError("malformed", f"{kind}: undecodable msgpack ({type(exc).__name__})") from None
    return _unpack(msg, kind)


def _field(msg: dict[str, Any], kind: str, name: str) -> Any:
    try:
        return msg[name]
    except KeyError:
        raise ProtocolError("missing", f"{kind}: missing field {name!r}") from None


def _array(msg: dict[str, Any], kind: str, name: str, n: int) -> np.ndarray:
    raw = _field(msg, kind, name)
    if not isinstance(raw, bytes):
        raise ProtocolError("type", f"{kind}.{name}: expected float64 bytes, got {type(raw).__name__}")
    if len(raw) != 8 * n:
        raise ProtocolError("length", f"{kind}.{name}: expected {n} float64, got {len(raw)} bytes")
    a = np.frombuffer(raw, dtype=_F64)
    if not np.isfinite(a).all():
        raise ProtocolError("nonfinite", f"{kind}.{name}: non-finite value")
    return a


def _bool(msg: dict[str, Any], kind: str, name: str, default: bool) -> bool:
    """An optional true/false field."""
    v = msg.get(name, default)
    if type(v) is not bool:
        raise ProtocolError("type", f"{kind}.{name}: expected true or false, got {type(v).__name__}")
    return v


def _int(msg: dict[str, Any], kind: str, name: str) -> int:
    v = _field(msg, kind, name)
    if not isinstance(v, int) or isinstance(v, bool):
        raise ProtocolError("type", f"{kind}.{name}: expected an integer, got {type(v).__name__}")
    if v < 0:
        raise ProtocolError("range", f"{kind}.{name}: negative ({v})")
    return v


def _float(msg: dict[str, Any], kind: str, name: str, default: float | None = None) -> float:
    if default is not None and name not in msg:
        return default
    v = _field(msg, kind, name)
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        raise ProtocolError("type", f"{kind}.{name}: expected a number, got {type(v).__name__}")
    if not math.isfinite(v):
        raise ProtocolError("nonfinite", f"{kind}.{name}: non-finite value")
    return float(v)


def _choice(
    msg: dict[str, Any], kind: str, name: str, choices: tuple[str, ...], default: str | None = None
) -> str:
    v = msg.get(name, default) if default is not None else _field(msg, kind, name)
    if not isinstance(v, str):
        raise ProtocolError("type", f"{kind}.{name}: expected a string, got {type(v).__name__}")
    if v not in choices:
        raise ProtocolError("range", f"{kind}.{name}: {_brief(v)} is not one of {', '.join(choices)}")
    return v


# --- records -------------------------------------------------------------------------------------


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


# --- sensors: server -> agent i ------------------------------------------------------------------

_NO_BASE = np.zeros(6)


def encode_sensors(
    seq: int,
    t: float,
    q: ArrayLike,
    dq: ArrayLike,
    tau: ArrayLike,
    ft: ArrayLike,
    gravity: ArrayLike,
    grasp: bool = True,
    base: ArrayLike = _NO_BASE,
    heading: float = 0.0,
    handle: ArrayLike | None = None,
) -> bytes:
    """One robot's local readings at tick `seq`. `ft` is [force, torque] in the sensor frame;
    `gravity` is the unit gravity direction in the robot's base frame; `grasp` is the robot's own
    gripper state (closed on the load or not); `base` is the base's odometry, [x, y, yaw] since
    the start in its start frame and [vx, vy, ω] in its own frame (zeros for a fixed base);
    `heading` is the base's yaw in the shared reference frame (rad); `handle` the pose of its
    own handle on the load while it is asked to join (7, base frame), else absent."""
    msg: dict[str, Any] = {
        "v": VERSION,
        "kind": "sensors",
        "seq": seq,
        "t": t,
        "grasp": bool(grasp),
        "q": pack_array(q),
        "dq": pack_array(dq),
        "tau": pack_array(tau),
        "ft": pack_array(ft),
        "gravity": pack_array(gravity),
        "base": pack_array(base),
        "heading": float(heading),
    }
    if handle is not None:
        msg["handle"] = pack_array(handle)
    return _packb(msg)


JOINTS = 7  # the joint arrays' length by default (a Panda's); an arm's own is n (swarm/arms.py)
_SENSOR_ARRAYS = (("q", JOINTS), ("dq", JOINTS), ("tau", JOINTS), ("ft", 6), ("gravity", 3), ("base", 6))
# One robot's six sensor arrays back to back, in `_SENSOR_ARRAYS` order, the joint arrays JOINTS
# wide: a sender that keeps them in one row of this many float64 encodes its message from the
# row's bytes (`encode_sensor_row`), taking the first n of each joint array for an arm of n.
SENSOR_ROW = sum(n for _, n in _SENSOR_ARRAYS)
_NAMES = tuple(name for name, _ in _SENSOR_ARRAYS)


def _sizes(joints: int) -> tuple[int, ...]:
    """The six arrays' lengths for an arm of `joints` joints."""
    return (joints, joints, joints, 6, 3, 6)


def _row_slices(joints: int) -> tuple[tuple[str, slice], ...]:
    """Each array's bytes in a `SENSOR_ROW` row, for an arm of `joints` joints."""
    starts = [sum(n for _, n in _SENSOR_ARRAYS[:j]) for j in range(6)]
    return tuple((name, slice(8 * a, 8 * (a + n))) for name, a, n in zip(_NAMES, starts, _sizes(joints)))


_ROW_SLICES = {j: _row_slices(j) for j in range(1, JOINTS + 1)}


def encode_sensor_row(
    seq: int,
    t: float,
    row: bytes,
    grasp: bool,
    heading: float,
    handle: bytes | None = None,
    joints: int = JOINTS,
) -> bytes:
    """The message `encode_sensors` makes, byte for byte, from one robot's arrays as raw
    little-endian float64 bytes (`SENSOR_ROW` values, in the order q, dq, tau, ft, gravity,
    base, the joint arrays `JOINTS` wide), for an arm of `joints` joints. The server reads every
    robot into one array per tick and encodes each message from its row's bytes, without a
    per-array conversion."""
    msg: dict[str, Any] = {"v": VERSION, "kind": "sensors", "seq": seq, "t": t, "grasp": grasp}
    for name, sl in _ROW_SLICES[joints]:
        msg[name] = row[sl]
    msg["heading"] = heading
    if handle is not None:
        msg["handle"] = handle
    return _packb(msg)


_SENSOR_FIELDS = operator.itemgetter("seq", "t", "heading", "grasp", *_NAMES)
_SENSOR_BYTES = {j: tuple(8 * n for n in _sizes(j)) for j in range(1, JOINTS + 1)}


def decode_sensors(payload: bytes, joints: int = JOINTS) -> SensorReading:
    """Decoded sensor message of an arm of `joints` joints (the receiver's own model: a message
    whose joint arrays have another length is refused, "length"). This runs every tick in every
    agent: a well-formed message takes one path of a few C-level calls (one lookup of all ten
    fields, one join of the six arrays, one length check, one finiteness test of all the values
    at once); anything else takes the field-by-field path, which raises the precise error."""
    m = _loads(payload, "sensors")
    try:
        seq, t, heading, grasp, *raws = _SENSOR_FIELDS(m)
        joined = bytearray().join(raws)  # TypeError unless all six are bytes
        sizes = _SENSOR_BYTES[joints]
    except (KeyError, TypeError):
        return _decode_sensors_checked(m, joints)
    if (
        type(seq) is not int
        or seq < 0
        or type(t) is not float
        or type(heading) is not float
        or type(grasp) is not bool
        or tuple(map(len, raws)) != sizes
        or not (math.isfinite(t) and math.isfinite(heading))
    ):
        return _decode_sensors_checked(m, joints)
    values = np.frombuffer(joined, dtype=_F64)  # writable, as the agent's kernels take it
    try:  # v·v is non-finite if any value is (or, harmlessly, if one is beyond 1e154)
        finite = math.isfinite(values.dot(values))
    except RuntimeWarning:  # with warnings as errors: an overflow, or a signalling NaN
        finite = False
    if not finite:
        return _decode_sensors_checked(m, joints)
    handle = m.get("handle")
    if handle is not None:
        return _decode_sensors_checked(m, joints)  # rare (a joining robot): the checked path
    return _reading(seq, t, grasp, heading, values, joints, None)


def _reading(
    seq: int, t: float, grasp: bool, heading: float, values: np.ndarray, n: int, handle: np.ndarray | None
) -> SensorReading:
    """The reading whose six arrays are `values` back to back (an arm of n joints)."""
    f = 3 * n
    return SensorReading(
        seq, t, grasp, heading, values[0:n], values[n : 2 * n], values[2 * n : f], values[f : f + 6],
        values[f + 6 : f + 9], values[f + 9 : f + 15], handle,
    )  # fmt: skip


def _decode_sensors_checked(m: dict[str, Any], joints: int = JOINTS) -> SensorReading:
    """`decode_sensors` field by field: the precise error for a malformed message (a value beyond
    1e154 is accepted here, where the fast path's v·v overflowed)."""
    k = "sensors"
    if joints not in _SENSOR_BYTES:
        raise ValueError(f"an arm has 1 to {JOINTS} joints, not {joints}")
    seq, t = m.get("seq"), m.get("t")
    if type(seq) is not int or seq < 0:
        _int(m, k, "seq")  # raises the precise error
    if type(t) is not float or not math.isfinite(t):
        t = _float(m, k, "t")  # raises, or accepts an int time
    heading = m.get("heading")
    if type(heading) is not float or not math.isfinite(heading):
        heading = _float(m, k, "heading")
    grasp = m.get("grasp")
    if type(grasp) is not bool:
        if "grasp" not in m:
            raise ProtocolError("missing", f"{k}: missing field 'grasp'")
        raise ProtocolError("type", f"{k}.grasp: expected true or false, got {type(grasp).__name__}")
    raws: list[bytes] = []
    get = m.get
    sizes = _sizes(joints)
    for name, n in zip(_NAMES, sizes):
        raw = get(name)
        if type(raw) is not bytes or len(raw) != 8 * n:
            _array(m, k, name, n)  # raises the precise missing, type or length error
        raws.append(raw)  # type: ignore[arg-type]  # checked just above
    values = np.frombuffer(bytearray().join(raws), dtype=_F64)  # writable, as a kernel takes it
    # v·v is non-finite if any value is (or, harmlessly, if one is beyond 1e154: the field
    # check below then finds nothing and the message is accepted)
    try:  # free unless raised (Python 3.11)
        finite = math.isfinite(values.dot(values))
    except RuntimeWarning:  # with warnings as errors: an overflow, or a signalling NaN
        finite = False
    if not finite:
        for name, n in zip(_NAMES, sizes):
            _array(m, k, name, n)  # raises for the first non-finite field
    assert isinstance(seq, int)
    handle = _array(m, k, "handle", 7).copy() if "handle" in m else None
    return _reading(seq, t, grasp, heading, values, joints, handle)


# --- command: agent i -> server ------------------------------------------------------------------


def encode_command(
    seq: int, tau: ArrayLike, status: str = "ok", base: ArrayLike | None = None, grip: str | None = None
) -> bytes:
    """Joint torques for tick `seq`, for a mobile base its velocity setpoint [vx, vy, ω] in its
    own frame (m/s, rad/s), and what its own gripper should do (GRIPS; None: nothing)."""
    msg = {"v": VERSION, "kind": "cmd", "seq": seq, "tau": pack_array(tau), "status": status}
    if base is not None:
        msg["base"] = pack_array(base)
    if grip is not None:
        msg["grip"] = grip
    return _packb(msg)


def decode_command(payload: bytes, joints: int = JOINTS) -> Command:
    """A command of an arm of `joints` joints (the robot's own model: torques of another count
    are refused, "length"), strictly checked. The server decodes every robot's every tick, so a
    well-formed message takes one fast path (exact types, one finiteness test over the torques);
    anything else goes through the field-by-field checks, which raise the precise error."""
    k = "cmd"
    m = _loads(payload, k)
    seq, tau, status = m.get("seq"), m.get("tau"), m.get("status")
    if (
        type(seq) is int
        and seq >= 0
        and type(tau) is bytes
        and len(tau) == 8 * joints
        and type(status) is str
        and status in AGENT_STATUSES
        and "base" not in m
        and "grip" not in m
    ):
        a = np.frombuffer(tau, dtype=_F64)
        # a Python float sum is non-finite if any value is (or, harmlessly, if finite values
        # beyond 1e307 overflow it: the field check then accepts them), and never warns
        if math.isfinite(sum(a.tolist())):
            return Command(seq, a, status, None)
    return Command(
        _int(m, k, "seq"),
        _array(m, k, "tau", joints),
        _choice(m, k, "status", AGENT_STATUSES),
        _array(m, k, "base", 3) if "base" in m else None,
        _choice(m, k, "grip", GRIPS) if "grip" in m else None,
    )


# --- leader wrench: leader CLI / launcher -> server ---------------------------------------------


def encode_leader(
    kind: str = "push",
    force: ArrayLike = (0, 0, 0),
    torque: ArrayLike = (0, 0, 0),
    point: ArrayLike = (0, 0, 0),
    frame: str = "world",
    duration: float = math.inf,
    ramp: float = DEFAULT_RAMP_S,
    start: float = -1.0,
    wobble: ArrayLike = (0, 0, 0),
    wobble_period: float = DEFAULT_WOBBLE_PERIOD_S,
    until_angle: float = 0.0,
    queued: bool = False,
) -> bytes:
    """A leader push (or release). `point` is on the load, in the load frame; `duration` is the
    time from onset to the start of the release ramp (inf: until released); `start` is the sim
    time of onset (negative: as soon as received). A human-like push may add a slowly varying
    force `wobble` (amplitudes along x, y, z, phases 0, π/2, π, period `wobble_period`) and end
    early once the load has turned `until_angle` rad about the torque's axis (0: never). A
    `queued` message begins when everything scheduled before it has ended; otherwise it replaces
    what is being applied when it takes effect."""
    return _packb(
        {
            "v": VERSION,
            "kind": "leader",
            "action": kind,
            "force": pack_array(force),
            "torque": pack_array(torque),
            "point": pack_array(point),
            "frame": frame,
            "duration": float(duration),
            "ramp": float(ramp),
            "start": float(start),
            "wobble": pack_array(wobble),
            "wobble_period": float(wobble_period),
            "until_angle": float(until_angle),
            "queued": bool(queued),
        }
    )


def decode_leader(payload: bytes) -> LeaderPush:
    k = "leader"
    m = _loads(payload, k)
    duration = _field(m, k, "duration")
    if duration != math.inf:  # inf is the one non-finite value allowed: "until released"
        duration = _float(m, k, "duration")
    out = LeaderPush(
        action=_choice(m, k, "action", LEADER_KINDS),
        force=_array(m, k, "force", 3),
        torque=_array(m, k, "torque", 3),
        point=_array(m, k, "point", 3),
        frame=_choice(m, k, "frame", LEADER_FRAMES),
        duration=duration,
        ramp=_float(m, k, "ramp"),
        start=_float(m, k, "start", -1.0),
        wobble=_array(m, k, "wobble", 3) if "wobble" in m else np.zeros(3),
        wobble_period=_float(m, k, "wobble_period", DEFAULT_WOBBLE_PERIOD_S),
        until_angle=_float(m, k, "until_angle", 0.0),
        queued=_bool(m, k, "queued", False),
    )
    if out.duration < 0 or out.ramp < 0:
        raise ProtocolError("range", f"{k}: duration and ramp must be non-negative")
    if out.wobble_period <= 0 or out.until_angle < 0:
        raise ProtocolError("range", f"{k}: wobble_period must be positive, until_angle non-negative")
    return out


# --- operator: operator CLI -> server ------------------------------------------------------------


def encode_operator(action: str, robot: int) -> bytes:
    """An operator command, e.g. `reset` of robot i's safe stop."""
    return _packb({"v": VERSION, "kind": "operator", "action": action, "robot": robot})


def decode_operator(payload: bytes) -> OperatorCommand:
    k = "operator"
    m = _loads(payload, k)
    return OperatorCommand(_choice(m, k, "action", OPERATOR_ACTIONS), _int(m, k, "robot"))


# --- ground-truth world state: server -> monitors ------------------------------------------------


def encode_world_state(
    seq: int,
    t: float,
    load_pose: ArrayLike,
    load_twist: ArrayLike,
    leader_wrench: ArrayLike,
    hand_poses: ArrayLike,
    answering: int,
    stopped: Sequence[int] = (),
    contexts: Sequence[int] = (),
    qpos: ArrayLike = (),
    mocap_pos: ArrayLike = (),
    mocap_quat: ArrayLike = (),
    leader_point: ArrayLike = (0.0, 0.0, 0.0),
) -> bytes:
    """`load_pose` is [pos, quat wxyz]; `load_twist` [linear, angular] in the world frame;
    `leader_wrench` the applied [force, torque] about the load's CoM (world); `hand_poses` N×7;
    `stopped` the robots in a safe stop; `contexts` each robot's context as it reported it;
    `qpos`, `mocap_pos` (K×3) and `mocap_quat` (K×4) the whole MuJoCo world's pose, and
    `leader_point` where the leader pushes (m, world), for a viewer that mirrors the world."""
    hp = np.asarray(hand_poses, dtype=_F64)
    mp, mq = np.asarray(mocap_pos, dtype=_F64), np.asarray(mocap_quat, dtype=_F64)
    return _packb(
        {
            "v": VERSION,
            "kind": "world",
            "seq": seq,
            "t": t,
            "n": int(hp.shape[0]),
            "load_pose": pack_array(load_pose),
            "load_twist": pack_array(load_twist),
            "leader_wrench": pack_array(leader_wrench),
            "hand_poses": pack_array(hp),
            "answering": answering,
            "stopped": [int(i) for i in stopped],
            "contexts": [int(c) for c in contexts],
            "qpos": pack_array(qpos),
            "mocap_pos": pack_array(mp),
            "mocap_quat": pack_array(mq),
            "leader_point": pack_array(leader_point),
        }
    )


def decode_world_state(payload: bytes) -> WorldState:
    k = "world"
    m = _loads(payload, k)
    n = _int(m, k, "n")
    return WorldState(
        seq=_int(m, k, "seq"),
        t=_float(m, k, "t"),
        n=n,
        load_pose=_array(m, k, "load_pose", 7),
        load_twist=_array(m, k, "load_twist", 6),
        leader_wrench=_array(m, k, "leader_wrench", 6),
        hand_poses=_array(m, k, "hand_poses", 7 * n).reshape(n, 7),
        answering=_int(m, k, "answering"),
        stopped=_ints(m, k, "stopped", n, 0, n - 1),
        contexts=_ints(m, k, "contexts", n, -1, 2**31 - 1),
        qpos=_optional_array(m, k, "qpos", WORLD_MAX_QPOS, 1),
        mocap_pos=_optional_array(m, k, "mocap_pos", 3 * WORLD_MAX_MOCAP, 3).reshape(-1, 3),
        mocap_quat=_optional_array(m, k, "mocap_quat", 4 * WORLD_MAX_MOCAP, 4).reshape(-1, 4),
        leader_point=_array(m, k, "leader_point", 3) if "leader_point" in m else np.zeros(3),
    )


def _optional_array(msg: dict[str, Any], kind: str, name: str, most: int, step: int) -> np.ndarray:
    """An optional float64 array of at most `most` values, a multiple of `step` of them
    (absent: empty), all finite."""
    raw = msg.get(name, b"")
    if not isinstance(raw, bytes):
        raise ProtocolError("type", f"{kind}.{name}: expected float64 bytes, got {type(raw).__name__}")
    if len(raw) % (8 * step) or len(raw) > 8 * most:
        what = f"{len(raw)} bytes, not a multiple of {step} float64 up to {most}"
        raise ProtocolError("length", f"{kind}.{name}: {what}")
    a = np.frombuffer(raw, dtype=_F64)
    if not np.isfinite(a).all():
        raise ProtocolError("nonfinite", f"{kind}.{name}: non-finite value")
    return a


def _ints(msg: dict[str, Any], kind: str, name: str, most: int, lo: int, hi: int) -> tuple[int, ...]:
    """An optional list of at most `most` integers in [lo, hi] (absent: empty)."""
    v = msg.get(name, [])
    if type(v) is not list or not all(type(x) is int for x in v):
        raise ProtocolError("type", f"{kind}.{name}: expected a list of integers")
    if len(v) > most:
        raise ProtocolError("length", f"{kind}.{name}: {len(v)} values for {most} robots")
    if not all(lo <= x <= hi for x in v):
        raise ProtocolError("range", f"{kind}.{name}: expected integers in [{lo}, {hi}]")
    return tuple(v)


# --- the world's description: server -> monitors, on query -------------------------------------

DESCRIPTION_MAX_BYTES = 1 << 20  # a resolved config is a few kB


def encode_description(world: str, tables: dict[str, Any]) -> bytes:
    """The world's resolved configuration (`SwarmConfig.to_tables()`), which a viewer rebuilds
    the MuJoCo world from; `world` is the world's name."""
    return _packb({"v": VERSION, "kind": "description", "world": world, "config": tables})


def decode_description(payload: bytes) -> tuple[str, dict[str, Any]]:
    """(world name, config tables); ProtocolError on anything else. The tables are checked by
    `SwarmConfig.from_tables`, not here."""
    k = "description"
    if len(payload) > DESCRIPTION_MAX_BYTES:
        raise ProtocolError("length", f"{k}: {len(payload)} bytes, more than {DESCRIPTION_MAX_BYTES}")
    m = _loads(payload, k)
    world, tables = _field(m, k, "world"), _field(m, k, "config")
    if not isinstance(world, str):
        raise ProtocolError("type", f"{k}.world: expected a string, got {type(world).__name__}")
    if not isinstance(tables, dict):
        raise ProtocolError("type", f"{k}.config: expected a map, got {type(tables).__name__}")
    return world, tables


# --- telemetry: agent i -> server (into the record only; no agent may read it) -------------------

TELEMETRY_MAX_ROWS = 16  # belief revisions or switches per message (10 ticks): more are refused
_CAUSE_MAX = 16  # characters of a switch's cause (its dimension's name)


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


def encode_telemetry(
    seq: int,
    t: float,
    wrench: ArrayLike | None,
    beliefs: ArrayLike,
    switches: tuple[Switch, ...] | list[Switch],
) -> bytes:
    b = np.asarray(beliefs, dtype=_F64).reshape(-1, 5)
    msg: dict[str, Any] = {
        "v": VERSION,
        "kind": "telemetry",
        "seq": seq,
        "t": t,
        "nb": int(b.shape[0]),
        "beliefs": pack_array(b),
        "switches": [
            [float(s.t), int(s.source), int(s.target), str(s.cause), float(s.wrench)] for s in switches
        ],
    }
    if wrench is not None:
        msg["wrench"] = pack_array(wrench)
    return _packb(msg)


def _switch(raw: Any) -> Switch:
    k = "telemetry"
    if not isinstance(raw, list) or len(raw) != 5:
        raise ProtocolError("type", f"{k}.switches: each is [t, from, to, cause, wrench], got {_brief(raw)}")
    t, source, target, cause, wrench = raw
    row = {"t": t, "from": source, "to": target, "wrench": wrench}
    out = Switch(
        _float(row, k, "t"), _int(row, k, "from"), _int(row, k, "to"), cause, _float(row, k, "wrench")
    )
    if not isinstance(cause, str) or not 0 < len(cause) <= _CAUSE_MAX:
        raise ProtocolError(
            "range", f"{k}.switches: a cause is 1 to {_CAUSE_MAX} characters, got {_brief(cause)}"
        )
    if max(out.source, out.target) > 64:
        raise ProtocolError("range", f"{k}.switches: context index above 64")
    return out


def decode_telemetry(payload: bytes) -> Telemetry:
    k = "telemetry"
    m = _loads(payload, k)
    nb = _int(m, k, "nb")
    switches = _field(m, k, "switches")
    if not isinstance(switches, list):
        raise ProtocolError("type", f"{k}.switches: expected a list, got {type(switches).__name__}")
    if nb > TELEMETRY_MAX_ROWS or len(switches) > TELEMETRY_MAX_ROWS:
        raise ProtocolError(
            "range", f"{k}: more than {TELEMETRY_MAX_ROWS} beliefs or switches in one message"
        )
    return Telemetry(
        seq=_int(m, k, "seq"),
        t=_float(m, k, "t"),
        wrench=_array(m, k, "wrench", 6) if "wrench" in m else None,
        beliefs=_array(m, k, "beliefs", 5 * nb).reshape(nb, 5),
        switches=tuple(_switch(s) for s in switches),
    )
