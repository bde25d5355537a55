"""An arm's MuJoCo spec from its own URDF in example-robot-data (swarm/arms.py), as the world
(physics_server/world.py) attaches it: a rigid hand, torque motors, the wrist F/T site, and the
links whose meshes MuJoCo cannot read drawn as capsules."""

from __future__ import annotations

import re

import mujoco
import numpy as np

from swarm import arms

# a <collision> element whose mesh is COLLADA (the file name is its group 1)
_UNDECODABLE = (
    r"<collision>(?:(?!</collision>).)*?"
    r'filename="([^"]+\.(?:dae|DAE))"'
    r"(?:(?!</collision>).)*?</collision>"
)
RENAMED = {"base": "arm_base"}  # an arm's link names that the world's own bodies take
_MJ_COMPILER = '<mujoco><compiler fusestatic="false" discardvisual="true" strippath="false"/></mujoco>'


def panda_spec() -> mujoco.MjSpec:
    """A fresh 7-DoF Panda spec: fingers removed (rigid hand), torque motors, wrist F/T."""
    return arm_spec("panda")


def _decodable(text: str) -> tuple[str, list[str]]:
    """The URDF without the collision geoms whose mesh MuJoCo cannot read (only STL, OBJ and
    MSH: the Kinova's are COLLADA), and the files dropped. Robots collide with nothing here, and
    their inertias are the URDF's own, so only the drawing of those links is lost."""
    dropped: list[str] = []

    def drop(m: re.Match[str]) -> str:
        dropped.append(m.group(1))
        return ""

    return re.sub(_UNDECODABLE, drop, text, flags=re.S), dropped


def world_urdf(name: str) -> str:
    """Arm `name`'s URDF as the world builds it (and the record describes it): the collision
    geoms MuJoCo cannot read dropped (`_decodable`), and a link whose name the world gives its
    own bodies (`base`: the UR5's and the Kinova's ROS base frames) renamed `RENAMED[name]`."""
    text, _ = _decodable(arms.urdf_text(name, arms.spec_of(name)))
    for old, new in RENAMED.items():
        text = re.sub(rf'(<(?:link|parent|child)\s+(?:name|link)=")({old})(")', rf"\g<1>{new}\3", text)
    return text


def arm_spec(name: str, dry_friction: bool = False) -> mujoco.MjSpec:
    """A fresh spec of arm `name` (swarm/arms.py) from its own URDF: every joint that is not the
    arm's removed (a rigid hand), a torque motor per joint limited to its URDF effort, and the
    wrist F/T site on the body beyond the flange (`ArmSpec.sensor`). The URDF's viscous joint
    damping is simulated; its dry friction only with `dry_friction` (`robot.dry_friction`)."""
    arm = arms.arm(name)
    text = re.sub(r"(<robot[^>]*>)", r"\1" + _MJ_COMPILER, world_urdf(name), count=1)
    spec = mujoco.MjSpec.from_string(text)
    for eq in list(spec.equalities):  # e.g. the Panda's finger mimic
        spec.delete(eq)
    for joint in [j for j in spec.joints if j.name not in arm.spec.joints]:
        spec.delete(joint)
    _stand_in_links(spec, arm.spec.joints)
    for geom in spec.geoms:  # robots touch nothing: no self, robot-robot or robot-load contacts
        geom.contype = 0
        geom.conaffinity = 0
    if not dry_friction:
        for joint in spec.joints:
            joint.frictionloss = 0.0
    for name, limit in zip(arm.spec.joints, arm.torque_limits):
        spec.add_actuator(
            name=name,
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            ctrllimited=True,
            ctrlrange=[-limit, limit],
            forcelimited=True,
            forcerange=[-limit, limit],
        )
    spec.body(arm.spec.sensor).add_site(name="ft", size=[0.01, 0, 0])
    spec.add_sensor(
        name="ft_force", type=mujoco.mjtSensor.mjSENS_FORCE, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="ft"
    )
    spec.add_sensor(
        name="ft_torque", type=mujoco.mjtSensor.mjSENS_TORQUE, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="ft"
    )
    return spec


STAND_IN_RADIUS = 0.035  # m: a link drawn as a capsule (its mesh unreadable)


def _stand_in_links(spec: mujoco.MjSpec, joints: tuple[str, ...]) -> None:
    """Draw each moving link that has no geom (its meshes dropped by `_decodable`) as a massless
    capsule from its origin to its child link's: the Kinova's links, whose meshes are COLLADA.
    The inertias stay the URDF's (each body's is explicit)."""
    moving = {j.parent.name for j in spec.joints if j.name in joints}
    for body in spec.bodies:
        if body.name not in moving or body.first_geom() is not None:
            continue
        child = body.first_body()
        tip = np.asarray(child.pos, float) if child is not None else np.array([0.0, 0.0, 0.05])
        if np.linalg.norm(tip) < 1e-3:  # a child at the same origin: a short stub along z
            tip = np.array([0.0, 0.0, 0.05])
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[0, 0, 0, *tip],
            size=[STAND_IN_RADIUS, 0, 0],
            mass=0,
            rgba=[0.55, 0.6, 0.7, 1],
        )
