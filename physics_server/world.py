"""The shared MuJoCo world, built in code with MjSpec from example-robot-data's URDFs (each arm's
spec: physics_server/arm_spec.py).

N arms (each robot its own model, swarm/arms.py: Pandas by default) stand around one free box
load; each TCP is welded to the load at its grasp pose. The wrist force/torque site sits on the
body beyond the flange, so it reads the hand plus its share of the load (docs/sensor-model.md).

Arrays over a team's joints are (n, MAX_JOINTS): row i is robot i's joints, base to tip, and an
arm with fewer joints leaves the rest of its row unused (`joint_mask` false there, zero).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from physics_server.arm_spec import arm_spec
from physics_server.layout import Layout
from swarm import arms
from swarm.arms import MAX_JOINTS
from swarm.config import CONTROL_PERIOD_S, RobotConfig, WorldConfig

TIMESTEP = CONTROL_PERIOD_S  # s: the physics step is one control tick
# the brakes' constraint time constant (s) and damping ratio: as stiff as the grasp welds; at rest
# under full gravity with no motor torque a braked arm drifts by a fraction of a milliradian
BRAKE_SOLREF = (0.004, 1.0)
BASE_JOINTS = ("base_x", "base_y", "base_yaw")


@dataclass(frozen=True)
class LoadSpec:
    mass: float  # kg
    com: np.ndarray  # (3,) centre of mass in the load frame (m)
    half_size: np.ndarray  # (3,) box half-sizes (m)


@dataclass(frozen=True)
class BaseParams:
    """An omnidirectional base: planar x, y, yaw joints driven by velocity servos (paper §5.2).

    The servo gains put the base's velocity time constant near 20 ms with the arm on it; the
    force limits cap its acceleration at a few m/s². The mass is `robot.base_mass`."""

    mass: float  # kg, the base alone
    kv_lin: float = 3000.0  # N·s/m
    kv_yaw: float = 150.0  # N·m·s/rad
    force_lin: float = 600.0  # N
    torque_yaw: float = 100.0  # N·m


@dataclass(frozen=True)
class RobotIndex:
    """Addresses of one robot's pieces in the compiled model (n: its arm's joint count)."""

    model: str  # its arm (swarm/arms.py)
    qpos: np.ndarray  # (n,) qpos addresses
    dof: np.ndarray  # (n,) dof addresses
    actuators: np.ndarray  # (n,) actuator ids
    force_adr: int  # sensordata address of the wrist force (3)
    torque_adr: int  # sensordata address of the wrist torque (3)
    ft_site: int
    tcp_body: int
    base_body: int
    base_qpos: np.ndarray  # (3,) x, y, yaw qpos addresses of a mobile base (empty if fixed)
    base_dof: np.ndarray  # (3,)
    base_act: np.ndarray  # (3,) velocity servo ids
    sensor_body: int  # the body the wrist sensor's site is on (the hand; what it carries hangs here)

    @property
    def n(self) -> int:
        """Its arm's joint count."""
        return len(self.qpos)


def box_inertia(mass: float, half: np.ndarray) -> np.ndarray:
    a, b, c = 2 * np.asarray(half)
    return mass / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])


class World:
    """A compiled world plus the indices that the server and the sensor model need."""

    def __init__(
        self,
        layout: Layout,
        load: LoadSpec,
        cfg: WorldConfig = WorldConfig(),
        robot: RobotConfig = RobotConfig(),
    ):
        """Args:
        layout: where the robots stand and what they hold.
        load: the load's mass, CoM and size.
        cfg: the grasp welds' solver parameters; `support`, a kinematic (mocap) block under
            the load that the server can lower; `grasp_close_s >= 0`, the welds start
            inactive and close at run time (`close_grasps`).
        robot: `mobile`, each arm stands on an omnidirectional base (`BaseParams`). Each
            robot's arm is its placement's `model`.
        """
        mobile, support, grasps_open = robot.mobile, cfg.support, cfg.grasp_close_s >= 0
        base_params = BaseParams(mass=robot.base_mass)
        self.layout, self.load_spec, self.mobile = layout, load, mobile
        spec = mujoco.MjSpec()
        spec.option.timestep = TIMESTEP
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.worldbody.add_geom(
            name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], rgba=[0.85, 0.85, 0.82, 1]
        )
        spec.worldbody.add_light(pos=[0, 0, 4], dir=[0, 0, -1])
        body = spec.worldbody.add_body(name="load", pos=layout.load_center)
        body.add_freejoint(name="load")
        body.explicitinertial = True
        body.mass = load.mass
        body.ipos = np.asarray(load.com, dtype=float)
        body.inertia = box_inertia(load.mass, load.half_size)
        body.add_geom(
            name="load", type=mujoco.mjtGeom.mjGEOM_BOX, size=load.half_size, rgba=[0.8, 0.5, 0.2, 1], mass=0
        )
        if support:  # a table top under the load, a little smaller, touching its underside
            top = layout.load_center[2] - load.half_size[2]
            half = np.array([load.half_size[0] * 0.6, load.half_size[1] * 0.6, 0.02])
            body = spec.worldbody.add_body(
                name="support", mocap=True, pos=[layout.load_center[0], layout.load_center[1], top - half[2]]
            )
            body.add_geom(name="support", type=mujoco.mjtGeom.mjGEOM_BOX, size=half, rgba=[0.4, 0.4, 0.45, 1])
        if cfg.post_gap_m >= 0:  # a column from the floor to above the load, in the load's way along X
            c, half = layout.load_center, load.half_size
            height = c[2] + half[2] + 0.2
            spec.worldbody.add_geom(
                name="post",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[cfg.post_half_m, cfg.post_half_m, height / 2],
                pos=[c[0] + half[0] + cfg.post_gap_m + cfg.post_half_m, c[1] + cfg.post_y_m, height / 2],
                rgba=[0.25, 0.35, 0.6, 1],
            )
        c, half = layout.load_center, load.half_size
        for k in range(len(cfg.posts) // 2):  # issue 28's gate and corridor, relative to the load's start
            height = c[2] + half[2] + 0.2
            spec.worldbody.add_geom(
                name=f"post{k + 1}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[cfg.post_half_m, cfg.post_half_m, height / 2],
                pos=[c[0] + cfg.posts[2 * k], c[1] + cfg.posts[2 * k + 1], height / 2],
                rgba=[0.25, 0.35, 0.6, 1],
            )
        for i, p in enumerate(layout.placements):
            if mobile:  # yaw is a joint, set at reset
                base = spec.worldbody.add_body(name=f"r{i}/base", pos=p.base_pos)
                _add_mobile_base(spec, base, f"r{i}/", base_params)
            else:
                yaw_quat = [np.cos(p.base_yaw / 2), 0, 0, np.sin(p.base_yaw / 2)]
                base = spec.worldbody.add_body(name=f"r{i}/base", pos=p.base_pos, quat=yaw_quat)
            base.add_site(name=f"r{i}/base", size=[0.02, 0, 0])
            frame = base.add_frame()
            spec.attach(arm_spec(p.model, robot.dry_friction), prefix=f"r{i}/", frame=frame)
        for i, p in enumerate(layout.placements):
            spec.add_equality(
                name=f"r{i}/grasp",
                type=mujoco.mjtEq.mjEQ_WELD,
                objtype=mujoco.mjtObj.mjOBJ_BODY,
                name1=f"r{i}/{arms.spec_of(p.model).tcp}",
                name2="load",
                solref=list(cfg.weld_solref),
                solimp=list(cfg.weld_solimp),
                active=not grasps_open,
            )
        for i, p in enumerate(layout.placements):  # each joint's brake: q held at a value set when it engages
            for j in arms.spec_of(p.model).joints:
                spec.add_equality(
                    name=f"r{i}/brake/{j}",
                    type=mujoco.mjtEq.mjEQ_JOINT,
                    name1=f"r{i}/{j}",
                    solref=list(BRAKE_SOLREF),
                    active=False,
                )
        self.spec = spec
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._index()
        self.reset()

    def _index(self) -> None:
        m = self.model
        self.robots: list[RobotIndex] = []
        for i, p in enumerate(self.layout.placements):
            arm = arms.spec_of(p.model)
            jids = [m.joint(f"r{i}/{j}").id for j in arm.joints]
            site = m.site(f"r{i}/ft").id
            self.robots.append(
                RobotIndex(
                    model=p.model,
                    qpos=m.jnt_qposadr[jids].copy(),
                    dof=m.jnt_dofadr[jids].copy(),
                    actuators=np.array([m.actuator(f"r{i}/{j}").id for j in arm.joints]),
                    force_adr=int(m.sensor_adr[m.sensor(f"r{i}/ft_force").id]),
                    torque_adr=int(m.sensor_adr[m.sensor(f"r{i}/ft_torque").id]),
                    ft_site=site,
                    tcp_body=m.body(f"r{i}/{arm.tcp}").id,
                    base_body=m.body(f"r{i}/base").id,
                    **self._base_index(i),
                    sensor_body=int(m.site_bodyid[site]),
                )
            )
        self.load_body = m.body("load").id
        self.load_qpos = int(m.jnt_qposadr[m.joint("load").id])
        self.load_dof = int(m.jnt_dofadr[m.joint("load").id])
        self.models = tuple(r.model for r in self.robots)
        self.joint_counts = np.array([r.n for r in self.robots])
        # (n, MAX_JOINTS): which entries of a team's joint arrays are joints, and their addresses
        # (an unused entry repeats its robot's last joint's, so that a gather reads a valid value)
        self.joint_mask = np.arange(MAX_JOINTS)[None, :] < self.joint_counts[:, None]
        self.uniform = bool(self.joint_mask.all())  # every arm has MAX_JOINTS joints
        self.qpos_pad = np.array([_pad(r.qpos) for r in self.robots])
        self.dof_pad = np.array([_pad(r.dof) for r in self.robots])
        self.act_ids = np.concatenate([r.actuators for r in self.robots])  # robot by robot
        self.joint_flat = np.flatnonzero(self.joint_mask)  # act_ids' entries in a flattened (n, 7) array
        if self.mobile:  # every base's yaw address and actuators, for `drive_bases`
            self._base_yaw_qpos = np.array([r.base_qpos[2] for r in self.robots])
            self._base_acts = np.array([r.base_act for r in self.robots])  # (n, 3)
        # (n,) kg: what each wrist sensor carries besides the load, the body its site is on and
        # everything hanging from it (the Panda's hand and fingers; nothing for the others)
        self.hand_mass = np.array([m.body_subtreemass[r.sensor_body] for r in self.robots])
        self.grasp_eqs = np.array([m.equality(f"r{i}/grasp").id for i in range(self.layout.n)])
        self.brake_eqs = [
            np.array([m.equality(f"r{i}/brake/{j}").id for j in arms.spec_of(r.model).joints])
            for i, r in enumerate(self.robots)
        ]
        support = _body_id(m, "support")
        self.support_mocap = int(m.body_mocapid[support]) if support >= 0 else -1
        self.load_geom = int(m.geom("load").id)
        self.post_geom = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "post"))  # -1: no post
        names = [m.geom(g).name for g in range(m.ngeom)]
        self.post_geoms = [
            g
            for g, name in enumerate(names)
            if name == "post" or name.startswith("post") and name[4:].isdigit()
        ]
        self._contact = np.empty(6)

    def _base_index(self, i: int) -> dict:
        m = self.model
        if not self.mobile:
            empty = np.zeros(0, dtype=int)
            return {"base_qpos": empty, "base_dof": empty, "base_act": empty}
        jids = [m.joint(f"r{i}/{j}").id for j in BASE_JOINTS]
        return {
            "base_qpos": m.jnt_qposadr[jids].copy(),
            "base_dof": m.jnt_dofadr[jids].copy(),
            "base_act": np.array([m.actuator(f"r{i}/{j}").id for j in BASE_JOINTS]),
        }

    def reset(self) -> None:
        """Robots at their grasp configurations, load at rest, welds set to that relative pose."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        for r, p in zip(self.robots, self.layout.placements):
            d.qpos[r.qpos] = p.q_grasp
            if self.mobile:
                d.qpos[r.base_qpos[2]] = p.base_yaw
        d.qpos[self.load_qpos : self.load_qpos + 3] = self.layout.load_center
        d.qpos[self.load_qpos + 3 : self.load_qpos + 7] = [1, 0, 0, 0]
        mujoco.mj_kinematics(m, d)
        for i, r in enumerate(self.robots):
            # eq_data for a weld: anchor on body2 (the load, its frame), the same point on body1
            # (the TCP, its frame), body2's orientation relative to body1, torquescale. The
            # anchor is the grasp point, so the weld's position error is measured there.
            eq = self.grasp_eqs[i]
            grasp = d.xpos[r.tcp_body]
            m.eq_data[eq, 3:6] = d.xmat[r.tcp_body].reshape(3, 3).T @ (grasp - d.xpos[r.tcp_body])
            self._weld_here(i, grasp)
            m.eq_data[eq, 10] = 1.0
        mujoco.mj_forward(m, d)

    def _weld_here(self, i: int, on_hand: np.ndarray) -> None:
        """Set robot i's weld to the present pose: its anchor on the load where the hand's anchor
        `on_hand` (world, m) is now, and the load's orientation relative to the hand as it is."""
        m, d, eq = self.model, self.data, self.grasp_eqs[i]
        load_R = d.xmat[self.load_body].reshape(3, 3)
        m.eq_data[eq, 0:3] = load_R.T @ (on_hand - d.xpos[self.load_body])
        mujoco.mju_mulQuat(
            m.eq_data[eq, 6:10], _conj(d.xquat[self.robots[i].tcp_body]), d.xquat[self.load_body]
        )

    def close_grasps(self) -> None:
        """Engage every weld: the hands take hold of the load where it is now."""
        self.data.eq_active[self.grasp_eqs] = 1

    def grasped(self, i: int) -> bool:
        return bool(self.data.eq_active[self.grasp_eqs[i]])

    def open_grasp(self, i: int) -> None:
        """Robot i lets go of the load."""
        self.data.eq_active[self.grasp_eqs[i]] = 0

    def close_grasp(self, i: int) -> None:
        """Robot i takes hold of the load again, where its hand is now (the caller checks that
        it is within reach of its grasp): the weld's anchor on the load and its relative
        orientation become the present ones, so the weld pulls nothing. A weld set to the old
        grasp would draw the hand the last millimetres onto it, against the arm's own impedance,
        which then holds that as a standing internal force; the share estimates of the team would
        take it for load and drift without end (docs/share-adaptation.md, "When one joins")."""
        m, d, eq, tcp = self.model, self.data, self.grasp_eqs[i], self.robots[i].tcp_body
        self._weld_here(i, d.xpos[tcp] + d.xmat[tcp].reshape(3, 3) @ m.eq_data[eq, 3:6])
        d.eq_active[eq] = 1

    def _grasp_target(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Robot i's grasp on the load as the world has it now: the weld's anchor on the load
        (3, m) and the hand's orientation there, load ⊗ (hand⁻¹ load)⁻¹ (4, wxyz), world frame."""
        m, d, eq, load = self.model, self.data, self.grasp_eqs[i], self.load_body
        p = d.xpos[load] + d.xmat[load].reshape(3, 3) @ m.eq_data[eq, 0:3]
        q = np.empty(4)
        mujoco.mju_mulQuat(q, d.xquat[load], _conj(m.eq_data[eq, 6:10]))
        return p, q

    def handle_pose(self, i: int) -> np.ndarray:
        """Where robot i's TCP must be to take hold of the load at its grasp, in its base frame
        (7: position m, quaternion wxyz): what a camera on its hand would see of its handle."""
        d, r = self.data, self.robots[i]
        p, q = self._grasp_target(i)
        base_R = d.xmat[r.base_body].reshape(3, 3)
        out = np.empty(7)
        out[:3] = base_R.T @ (p - d.xpos[r.base_body])
        mujoco.mju_mulQuat(out[3:], _conj(d.xquat[r.base_body]), q)
        return out

    def grasp_error(self, i: int) -> tuple[float, float]:
        """How far robot i's hand is from its grasp on the load: the distance (m) between the
        weld's two anchors and the angle (rad) between the hand's orientation and the grasp's."""
        m, d, eq, tcp = self.model, self.data, self.grasp_eqs[i], self.robots[i].tcp_body
        on_load, want = self._grasp_target(i)
        on_hand = d.xpos[tcp] + d.xmat[tcp].reshape(3, 3) @ m.eq_data[eq, 3:6]
        err, vel = np.empty(4), np.empty(3)
        mujoco.mju_mulQuat(err, want, _conj(d.xquat[tcp]))
        mujoco.mju_quat2Vel(vel, err, 1.0)
        return float(np.linalg.norm(on_load - on_hand)), float(np.linalg.norm(vel))

    def brake(self, i: int) -> None:
        """Engage robot i's joint brakes: each joint is held where it is now (a stiff equality
        constraint q = q_now, as the Panda's brakes hold against any motor torque)."""
        m, d, r = self.model, self.data, self.robots[i]
        eqs = self.brake_eqs[i]
        m.eq_data[eqs, 0] = d.qpos[r.qpos] - m.qpos0[r.qpos]  # mjEQ_JOINT: q − q0 = c0
        m.eq_data[eqs, 1:5] = 0.0
        d.eq_active[eqs] = 1

    def release_brake(self, i: int) -> None:
        self.data.eq_active[self.brake_eqs[i]] = 0

    def braked(self, i: int) -> bool:
        return bool(self.data.eq_active[self.brake_eqs[i][0]])

    def lower_support(self, dz: float) -> None:
        if self.support_mocap >= 0:
            self.data.mocap_pos[self.support_mocap, 2] -= dz

    def drive_bases(self, cmd: np.ndarray) -> None:
        """Velocity setpoints of every mobile base; `cmd` is N×3 [vx, vy, ω] in each base's
        own frame (what an omnidirectional base's driver takes), turned into world-axis joint
        velocities at the current yaw."""
        d = self.data
        yaw = d.qpos[self._base_yaw_qpos]
        cy, sy = np.cos(yaw), np.sin(yaw)
        vx, vy = cmd[:, 0], cmd[:, 1]
        d.ctrl[self._base_acts] = np.stack([cy * vx - sy * vy, sy * vx + cy * vy, cmd[:, 2]], axis=1)

    def base_poses(self) -> np.ndarray:
        """N×3 planar pose [x, y, yaw] of each base in the world (fixed bases too)."""
        out = np.array([(p.base_pos[0], p.base_pos[1], p.base_yaw) for p in self.layout.placements])
        if self.mobile:  # the joints count from the placement, the yaw joint from zero
            for i, r in enumerate(self.robots):
                out[i, :2] += self.data.qpos[r.base_qpos[:2]]
                out[i, 2] = self.data.qpos[r.base_qpos[2]]
        return out

    # --- ground truth ----------------------------------------------------------------------------
    def load_pose(self) -> np.ndarray:
        """[position of the load frame's origin, quaternion wxyz] in the world."""
        return self.data.qpos[self.load_qpos : self.load_qpos + 7].copy()

    def contact_force(self) -> np.ndarray:
        """The force (3, N, world frame) that the posts apply to the load now: the sum over
        their contacts of MuJoCo's contact force, turned out of each contact's frame. Zero without
        a post. MuJoCo's force is the one geom1 applies to geom2, along the frame's normal from
        geom1 to geom2."""
        out = np.zeros(3)
        if not self.post_geoms:
            return out
        m, d, f = self.model, self.data, self._contact
        load, posts = self.load_geom, self.post_geoms
        for k in range(d.ncon):
            c = d.contact[k]
            g1, g2 = int(c.geom1), int(c.geom2)
            if not (g1 == load and g2 in posts or g2 == load and g1 in posts):
                continue
            mujoco.mj_contactForce(m, d, k, f)
            on_second = c.frame.reshape(3, 3).T @ f[:3]
            out += on_second if int(c.geom2) == self.load_geom else -on_second
        return out

    def load_twist(self) -> np.ndarray:
        """[linear velocity of the load origin, angular velocity], world frame."""
        d = self.data
        v = d.qvel[self.load_dof : self.load_dof + 6]  # free joint: linear world, angular body frame
        w_world = d.xmat[self.load_body].reshape(3, 3) @ v[3:]
        return np.concatenate([v[:3], w_world])

    def joint_values(self, values: np.ndarray, addresses: np.ndarray) -> np.ndarray:
        """(n, MAX_JOINTS) of `values` (qpos, qvel, ...) at a team's padded `addresses`, zero
        where an arm has no joint."""
        out = values[addresses]
        if not self.uniform:
            out[~self.joint_mask] = 0.0
        return out

    def hand_poses(self) -> np.ndarray:
        """N×7: each TCP's [position, quaternion wxyz] in the world."""
        d = self.data
        ids = [r.tcp_body for r in self.robots]
        return np.hstack([d.xpos[ids], d.xquat[ids]])

    def wrist_wrenches(self) -> np.ndarray:
        """N×6 true (noise-free) wrist F/T readings, rotated into the world frame."""
        d = self.data
        out = np.empty((self.layout.n, 6))
        for i, r in enumerate(self.robots):
            R = d.site_xmat[r.ft_site].reshape(3, 3)
            out[i, :3] = R @ d.sensordata[r.force_adr : r.force_adr + 3]
            out[i, 3:] = R @ d.sensordata[r.torque_adr : r.torque_adr + 3]
        return out

    def load_com(self) -> np.ndarray:
        return self.data.xipos[self.load_body].copy()


def _pad(addresses: np.ndarray) -> np.ndarray:
    """A robot's joint addresses padded to MAX_JOINTS with its last one."""
    return np.concatenate([addresses, np.full(MAX_JOINTS - len(addresses), addresses[-1])])


def _body_id(m: mujoco.MjModel, name: str) -> int:
    """The body's id, or −1 if the model has none of that name."""
    return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)


def _add_mobile_base(spec: mujoco.MjSpec, body, prefix: str, p: BaseParams) -> None:
    """Planar x, y (world axes) and yaw joints on `body`, each with a velocity servo."""
    body.add_geom(
        name=f"{prefix}base",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.3, 0.25, 0.05],
        pos=[0, 0, -0.05],
        mass=p.mass,
        contype=0,
        conaffinity=0,
        rgba=[0.3, 0.3, 0.35, 1],
    )
    for name, kind, axis in zip(
        BASE_JOINTS,
        (mujoco.mjtJoint.mjJNT_SLIDE,) * 2 + (mujoco.mjtJoint.mjJNT_HINGE,),
        ([1, 0, 0], [0, 1, 0], [0, 0, 1]),
    ):
        body.add_joint(name=f"{prefix}{name}", type=kind, axis=axis)
        kv, limit = (p.kv_yaw, p.torque_yaw) if name == "base_yaw" else (p.kv_lin, p.force_lin)
        spec.add_actuator(
            name=f"{prefix}{name}",
            target=f"{prefix}{name}",
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            gainprm=[kv] + [0] * 9,
            biasprm=[0, 0, -kv] + [0] * 7,
            forcelimited=True,
            forcerange=[-limit, limit],
        )


def _conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])
