"""Wire messages' codecs: msgpack maps with a schema version; arrays travel as raw little-endian
float64. The records they decode into are in swarm/messages.py; the telemetry's codec is in
swarm/telemetry_codec.py.

Decoding is strict. Any problem raises `ProtocolError` (swarm/wire.py), whose `reason` is one of
`REASONS`, so a receiver can count rejections by reason and carry on.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from swarm import messages
from swarm.config import DEFAULT_RAMP_S, DEFAULT_WOBBLE_PERIOD_S
from swarm.messages import JOINTS
from swarm.wire import (
    _F64,
    VERSION,
    ProtocolError,
    _array,
    _bool,
    _choice,
    _field,
    _float,
    _int,
    _ints,
    _loads,
    _optional_array,
    _packb,
    pack_array,
)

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


def decode_sensors(payload: bytes, joints: int = JOINTS) -> messages.SensorReading:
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
) -> messages.SensorReading:
    """The reading whose six arrays are `values` back to back (an arm of n joints)."""
    f = 3 * n
    return messages.SensorReading(
        seq, t, grasp, heading, values[0:n], values[n : 2 * n], values[2 * n : f], values[f : f + 6],
        values[f + 6 : f + 9], values[f + 9 : f + 15], handle,
    )  # fmt: skip


def _decode_sensors_checked(m: dict[str, Any], joints: int = JOINTS) -> messages.SensorReading:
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


def decode_command(payload: bytes, joints: int = JOINTS) -> messages.Command:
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
        and status in messages.AGENT_STATUSES
        and "base" not in m
        and "grip" not in m
    ):
        a = np.frombuffer(tau, dtype=_F64)
        # a Python float sum is non-finite if any value is (or, harmlessly, if finite values
        # beyond 1e307 overflow it: the field check then accepts them), and never warns
        if math.isfinite(sum(a.tolist())):
            return messages.Command(seq, a, status, None)
    return messages.Command(
        _int(m, k, "seq"),
        _array(m, k, "tau", joints),
        _choice(m, k, "status", messages.AGENT_STATUSES),
        _array(m, k, "base", 3) if "base" in m else None,
        _choice(m, k, "grip", messages.GRIPS) if "grip" in m else None,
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


def decode_leader(payload: bytes) -> messages.LeaderPush:
    k = "leader"
    m = _loads(payload, k)
    duration = _field(m, k, "duration")
    if duration != math.inf:  # inf is the one non-finite value allowed: "until released"
        duration = _float(m, k, "duration")
    out = messages.LeaderPush(
        action=_choice(m, k, "action", messages.LEADER_KINDS),
        force=_array(m, k, "force", 3),
        torque=_array(m, k, "torque", 3),
        point=_array(m, k, "point", 3),
        frame=_choice(m, k, "frame", messages.LEADER_FRAMES),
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


def decode_operator(payload: bytes) -> messages.OperatorCommand:
    k = "operator"
    m = _loads(payload, k)
    return messages.OperatorCommand(_choice(m, k, "action", messages.OPERATOR_ACTIONS), _int(m, k, "robot"))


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


def decode_world_state(payload: bytes) -> messages.WorldState:
    k = "world"
    m = _loads(payload, k)
    n = _int(m, k, "n")
    return messages.WorldState(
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
        qpos=_optional_array(m, k, "qpos", messages.WORLD_MAX_QPOS, 1),
        mocap_pos=_optional_array(m, k, "mocap_pos", 3 * messages.WORLD_MAX_MOCAP, 3).reshape(-1, 3),
        mocap_quat=_optional_array(m, k, "mocap_quat", 4 * messages.WORLD_MAX_MOCAP, 4).reshape(-1, 4),
        leader_point=_array(m, k, "leader_point", 3) if "leader_point" in m else np.zeros(3),
    )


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
