"""The arms a robot may be (issue 16), each described by its own URDF in `example-robot-data`.

An arm is named by its model (`panda`, `xarm7`, `ur5`, `kinova`). What the project needs of an
arm, and where each part comes from:

- its joints: the URDF's revolute joints named in `ArmSpec.joints`, base to tip. A continuous
  joint (the Kinova's 1, 4 and 6) is read as revolute over the range its URDF gives;
- its torque limits: the URDF's effort limits, never typed here; its velocity and position
  limits the same way;
- its torque rate limit: per model in `ArmSpec.rate_nm_per_tick` (docs/arms.md says why);
- its flange (where the wrist F/T site goes) and its TCP (where it grasps): links of its URDF;
- every moving link's mass and inertia, from the URDF (checked present, never typed here).

Joints that are not the arm's (a gripper's fingers) are locked at zero: the hand is rigid, as
the Panda's already is. An unknown model, a missing URDF and a URDF that lacks a part are each
one line (`ArmError`), naming the part.
"""

from __future__ import annotations

import functools
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from swarm.config_agent import ROBOT_MODELS
from swarm.config_tables import ConfigError
from swarm.messages import JOINTS
from swarm.robot_description import share_dir

MAX_JOINTS = JOINTS  # the wire's joint arrays (swarm/messages.py): the most joints an arm here has


class ArmError(ConfigError):
    """An arm that cannot be used: an unknown model name, or a description that lacks a part."""


class ArmSpec(NamedTuple):
    """Where an arm's description is and which of its parts are which (names in its URDF).

    Attributes:
        urdf: the URDF's path under example-robot-data's `robots/` folder.
        joints: the arm's actuated joints, base to tip.
        flange: the link the wrist F/T sensor is mounted on.
        sensor: the body on the far side of the sensor, fixed to the flange: the sensor reads
            what this body and everything beyond it exert (the Panda's hand; the others' TCP).
        tcp: the link (or frame) the arm grasps with.
        rate_nm_per_tick: the largest change of a joint torque command per 1 ms tick (N·m).
    """

    urdf: str
    joints: tuple[str, ...]
    flange: str
    sensor: str
    tcp: str
    rate_nm_per_tick: float


ARMS: dict[str, ArmSpec] = {
    "panda": ArmSpec(
        urdf="panda_description/urdf/panda.urdf",
        joints=tuple(f"panda_joint{i}" for i in range(1, 8)),
        flange="panda_link8",
        sensor="panda_hand",
        tcp="panda_hand_tcp",
        rate_nm_per_tick=1.0,  # the FCI's 1000 N·m/s
    ),
    "xarm7": ArmSpec(
        urdf="xarm_description/urdf/xarm7.urdf",
        joints=tuple(f"joint{i}" for i in range(1, 8)),
        flange="link7",
        sensor="link_eef",
        tcp="link_eef",
        rate_nm_per_tick=1.0,
    ),
    "ur5": ArmSpec(
        urdf="ur_description/urdf/ur5_robot.urdf",
        joints=tuple(
            f"{j}_joint" for j in ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
        ),
        flange="wrist_3_link",
        sensor="tool0",
        tcp="tool0",
        rate_nm_per_tick=1.0,
    ),
    "kinova": ArmSpec(
        urdf="kinova_description/robots/kinova.urdf",
        joints=tuple(f"j2s6s200_joint_{i}" for i in range(1, 7)),
        flange="j2s6s200_link_6",
        sensor="j2s6s200_end_effector",
        tcp="j2s6s200_end_effector",
        rate_nm_per_tick=1.0,
    ),
}


assert tuple(sorted(ARMS)) == ROBOT_MODELS, "config_agent.ROBOT_MODELS must name the arms described here"


class Arm(NamedTuple):
    """An arm as its URDF describes it (SI units; arrays over its joints, base to tip).

    Attributes:
        name: its model name.
        spec: where its parts are.
        urdf_path: its URDF file.
        torque_limits: (n,) N·m, the URDF's effort limits.
        velocity_limits: (n,) rad/s.
        lower, upper: (n,) rad, the joints' ranges.
        moving_mass: kg, the mass of every link the joints move (the hand's included).
    """

    name: str
    spec: ArmSpec
    urdf_path: Path
    torque_limits: np.ndarray
    velocity_limits: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    moving_mass: float

    @property
    def n(self) -> int:
        """The number of joints."""
        return len(self.spec.joints)

    @property
    def redundant(self) -> bool:
        """More joints than the six of a pose: a self-motion exists."""
        return self.n > 6


def arm_names() -> list[str]:
    return sorted(ARMS)


def spec_of(name: str) -> ArmSpec:
    """The spec of a model name; an unknown one is refused in one line, naming the known ones."""
    if not isinstance(name, str) or name not in ARMS:
        raise ArmError(f"unknown robot model {name!r} (known: {', '.join(arm_names())})")
    return ARMS[name]


def urdf_text(name: str, spec: ArmSpec) -> str:
    """The URDF with `package://` URIs made absolute and continuous joints read as revolute
    (over the range their `<limit>` gives)."""
    path = share_dir() / "example-robot-data" / "robots" / spec.urdf
    if not path.is_file():
        raise ArmError(f"robot model {name}: example-robot-data has no {spec.urdf}")
    text = path.read_text().replace("package://", str(share_dir()) + "/")
    return re.sub(r'type\s*=\s*"continuous"', 'type="revolute"', text)


@functools.cache
def beyond_sensor(name: str) -> frozenset[str]:
    """The URDF joints whose child link is the sensor's body or hangs from it: what the wrist
    sensor carries (the Panda's hand joint and its fingers' joints, locked)."""
    spec = spec_of(name)
    root = ET.fromstring(urdf_text(name, spec))
    children: dict[str, list[tuple[str, str]]] = {}
    for j in root.findall("joint"):
        up, down = j.find("parent"), j.find("child")
        if up is not None and down is not None:
            children.setdefault(up.get("link", ""), []).append((j.get("name", ""), down.get("link", "")))
    into = [
        j.get("name", "")
        for j in root.findall("joint")
        if (c := j.find("child")) is not None and c.get("link") == spec.sensor
    ]
    out, todo = set(into), [spec.sensor]
    while todo:
        for joint, link in children.get(todo.pop(), []):
            out.add(joint)
            todo.append(link)
    return frozenset(out)


@functools.cache
def arm(name: str) -> Arm:
    """Arm `name`, read from its URDF and checked (`describe`)."""
    spec = spec_of(name)
    return describe(name, spec, urdf_text(name, spec))


def model(name: str) -> pin.Model:
    """The arm's Pinocchio model from its own URDF, with every joint that is not the arm's
    (fingers, a gripper) locked at zero: nq = nv = the arm's joint count. A new one each call,
    since its owner changes it (`RobotModel.set_share` lumps the share into the last link)."""
    spec = spec_of(name)
    return _reduced(name, spec, urdf_text(name, spec))


def _reduced(name: str, spec: ArmSpec, text: str) -> pin.Model:
    try:
        full = pin.buildModelFromXML(text)
    except (RuntimeError, ValueError) as exc:
        raise ArmError(f"robot model {name}: its URDF does not parse ({str(exc).splitlines()[0]})") from None
    for j in spec.joints:
        if not full.existJointName(j):
            raise ArmError(f"robot model {name}: its URDF has no joint {j!r}")
        jm = full.joints[full.getJointId(j)]
        if jm.nq != 1 or jm.nv != 1:
            raise ArmError(f"robot model {name}: joint {j!r} is not a single revolute or prismatic joint")
    others = [i for i in range(1, full.njoints) if full.names[i] not in spec.joints]
    return pin.buildReducedModel(full, others, pin.neutral(full)) if others else full


def describe(name: str, spec: ArmSpec, text: str) -> Arm:
    """The arm from URDF `text`, refusing in one line a description that lacks a part: a joint,
    the flange or TCP link, an effort limit, a joint range, or a moving link's inertia."""
    m = _reduced(name, spec, text)
    if not 6 <= len(spec.joints) <= MAX_JOINTS:
        raise ArmError(f"robot model {name}: {len(spec.joints)} joints (an arm here has 6 to {MAX_JOINTS})")
    for link in (spec.flange, spec.sensor, spec.tcp):
        if not m.existFrame(link):
            raise ArmError(f"robot model {name}: its URDF has no link {link!r}")
    ids = [m.getJointId(j) for j in spec.joints]
    if ids != sorted(ids):
        raise ArmError(f"robot model {name}: its joints {', '.join(spec.joints)} are not in chain order")
    last = ids[-1]
    for link in (spec.flange, spec.sensor, spec.tcp):
        if m.frames[m.getFrameId(link)].parentJoint != last:
            raise ArmError(
                f"robot model {name}: link {link!r} is not fixed beyond its last joint {spec.joints[-1]!r}"
            )
    idx = np.array([m.idx_vs[i] for i in ids])
    effort = np.asarray(m.effortLimit)[idx]
    lower, upper = np.asarray(m.lowerPositionLimit)[idx], np.asarray(m.upperPositionLimit)[idx]
    for j, e, lo, hi in zip(spec.joints, effort, lower, upper):
        if not (np.isfinite(e) and e > 0):
            raise ArmError(f"robot model {name}: joint {j!r} has no effort limit in its URDF")
        if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
            raise ArmError(f"robot model {name}: joint {j!r} has no range in its URDF")
    for i in ids:  # every link a joint moves carries its own inertia
        inertia = m.inertias[i]
        if not inertia.mass > 0:
            raise ArmError(f"robot model {name}: the link moved by {m.names[i]!r} has no inertia in its URDF")
    moving = float(sum(m.inertias[i].mass for i in range(1, m.njoints)))
    return Arm(
        name=name,
        spec=spec,
        urdf_path=share_dir() / "example-robot-data" / "robots" / spec.urdf,
        torque_limits=effort.copy(),
        velocity_limits=np.asarray(m.velocityLimit)[idx].copy(),
        lower=lower.copy(),
        upper=upper.copy(),
        moving_mass=moving,
    )
