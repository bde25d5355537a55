"""The agent's own model of its robot: Pinocchio from its own arm's URDF (swarm/arms.py: the
Panda's by default, 7 DoF, fingers locked), with the agent's belief about its load share lumped
into the hand (paper eq. 1)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from agents.fastmath import inv
from agents.law_kernel import symmetrize
from swarm import arms

GRAVITY = 9.81  # m/s²; the sensors give only its direction
_NO_TWIST = np.zeros(3)  # a fixed base's odometry [vx, vy, ω]


class RobotModel:
    """Per-tick kinematics and dynamics of one arm, computed once and shared by every law.

    Frames follow pinocchio: `base_*` quantities are in the robot's base frame (link0);
    `base_J_tcp` is the 6×7 TCP Jacobian in LOCAL_WORLD_ALIGNED, i.e. [linear; angular];
    `hand_J` is the hand's (sensor's) Jacobian in its own frame (LOCAL).
    """

    def __init__(
        self,
        share_mass: float = 0.0,
        share_com: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
        *,
        arm: str = "panda",
    ):
        """Args:
        share_mass: kg, the believed share (eq. 1).
        share_com: (3,) m, its CoM in the TCP frame.
        arm: the robot model (swarm/arms.py); its URDF gives the joints, the TCP and the hand
            (the body beyond the wrist sensor, `ArmSpec.sensor`).
        """
        spec = arms.spec_of(arm)
        self.arm = arm
        self.model = arms.model(arm)
        self._arm_inertia = self.model.inertias[self.model.njoints - 1].copy()
        self.data = self.model.createData()
        self.tcp = self.model.getFrameId(spec.tcp)
        self.hand = self.model.getFrameId(spec.sensor)
        self.set_share(share_mass, share_com)
        self.hand_inertia = self._beyond_sensor_inertia()
        self.M, self.nle, self.gravity = self.data.M, self.data.nle, self.data.g  # views
        # M once `update` has mirrored it: symmetric, so its transpose is M itself, a C-order view
        # of the same memory (what the compiled kernels take, without a copy per tick)
        self.M_c = self.M.T
        self._gravity = self.model.gravity.linear  # a view of the model's gravity (m/s²)
        # the joints' own viscous friction B, from the URDF (<dynamics damping>), compensated in
        # nle. Its dry friction (<dynamics friction>) is not: a compensation F·sign(q̇) fed back
        # from the measured speed is a negative damping of slope F/ε about rest, which set the
        # xArm's wrist into a limit cycle (docs/arms.md)
        self.joint_damping = np.asarray(self.model.damping, dtype=float).copy()
        self._viscous = bool(self.joint_damping.any())
        self._friction = np.zeros(self.model.nv)  # B q̇ of the tick (a buffer: no array per tick)
        self._tcp_R_hand = self.hand_T_tcp.rotation.T.copy()

    def _beyond_sensor_inertia(self) -> pin.Inertia:
        """Inertia of what the wrist sensor carries (the hand's body and every link fixed beyond
        it: the Panda's hand and fingers; nothing for an arm whose TCP is the sensor's body and
        massless), in the hand frame. Fixed links' inertias live on their FIXED_JOINT frames."""
        m = self.model
        last = m.njoints - 1
        joint_T_hand = m.frames[self.hand].placement
        beyond = arms.beyond_sensor(self.arm)  # the URDF's joints into and past the hand
        total = pin.Inertia.Zero()
        for f in m.frames:
            if (
                f.name in beyond
                and f.parentJoint == last
                and f.type == pin.FrameType.FIXED_JOINT
                and f.inertia.mass > 0
            ):
                total += joint_T_hand.actInv(f.placement).act(f.inertia)
        return total

    @property
    def hand_T_tcp(self) -> pin.SE3:
        frames = self.model.frames
        return frames[self.hand].placement.actInv(frames[self.tcp].placement)

    def sensor_side_inertia(self) -> pin.Inertia:
        """Hand, fingers and the believed load share, in the hand (sensor) frame."""
        share = pin.Inertia(self.share_mass, self.share_com, np.zeros((3, 3)))
        return self.hand_inertia + self.hand_T_tcp.act(share)

    def set_share(self, mass: float, tcp_com: Sequence[float] | np.ndarray) -> None:
        """Lump a point mass `mass` at `tcp_com` (TCP frame) into the last link (eq. 1)."""
        self.share_mass, self.share_com = float(mass), np.asarray(tcp_com, dtype=float).copy()
        last = self.model.njoints - 1
        joint_T_tcp = self.model.frames[self.tcp].placement
        share = pin.Inertia(self.share_mass, joint_T_tcp.act(self.share_com), np.zeros((3, 3)))
        self.model.inertias[last] = self._arm_inertia + share

    def update(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Everything the laws and estimators use this tick, computed once: M, C q̇ + g, the TCP
        pose, Jacobian and its time derivative (base frame), the hand's Jacobian and derivative
        in its own frame. One Pinocchio pass computes the joint quantities (its joint Jacobians'
        time variation too, as a separate pass would, to the bit), then the frames."""
        m, d = self.model, self.data
        pin.computeAllTerms(m, d, q, dq)  # M (upper triangle), nle, g, joint J and J̇, kinematics
        tcp = pin.updateFramePlacement(m, d, self.tcp)
        self.base_p_tcp, self.base_R_tcp = tcp.translation, tcp.rotation
        symmetrize(self.M_c)
        if self._viscous:  # the URDF's viscous joint friction, compensated: C q̇ + g + B q̇
            np.multiply(self.joint_damping, dq, out=self._friction)
            self.nle += self._friction
        self.base_J_tcp = pin.getFrameJacobian(m, d, self.tcp, pin.LOCAL_WORLD_ALIGNED)
        self.base_dJ_tcp = pin.getFrameJacobianTimeVariation(m, d, self.tcp, pin.LOCAL_WORLD_ALIGNED)
        self.dq = dq
        self.base_twist = _NO_TWIST  # until a moving base reports its own

    @property
    def hand_J(self) -> np.ndarray:
        """The hand's Jacobian in its own frame (LOCAL), from Pinocchio on demand (the wrist
        wrench kernel derives the hand's motion from the TCP's instead)."""
        out: np.ndarray = pin.getFrameJacobian(self.model, self.data, self.hand, pin.LOCAL)
        return out

    @property
    def hand_dJ(self) -> np.ndarray:
        """Its time variation (LOCAL)."""
        out: np.ndarray = pin.getFrameJacobianTimeVariation(self.model, self.data, self.hand, pin.LOCAL)
        return out

    @property
    def Minv(self) -> np.ndarray:
        """M⁻¹ (the law solves with M's Cholesky factor instead; for checks and tests)."""
        out: np.ndarray = inv(self.M)
        return out

    @property
    def base_R_hand(self) -> np.ndarray:
        """The hand's orientation in the base frame (rigid with the TCP)."""
        out: np.ndarray = self.base_R_tcp.dot(self._tcp_R_hand)
        return out

    def add_base_motion(self, base_twist: np.ndarray) -> None:
        """A moving base's odometry [vx, vy, ω] (its own frame), for `world_v_tcp`."""
        self.base_twist = base_twist

    @property
    def base_v_tcp(self) -> np.ndarray:
        """The TCP's twist relative to the base, J q̇ (base frame, [linear; angular])."""
        out: np.ndarray = self.base_J_tcp.dot(self.dq)
        return out

    @property
    def world_v_tcp(self) -> np.ndarray:
        """The TCP's twist relative to the world, in base-frame axes: v + v_b + ω ẑ × p, with the
        base's odometry [v_b; ω] (zero for a fixed base). The compiled law computes the same
        (agents/law_kernel.py::tcp_twists)."""
        vx, vy, wz = self.base_twist
        p = self.base_p_tcp
        v = self.base_v_tcp
        v[0] += vx - wz * p[1]
        v[1] += vy + wz * p[0]
        v[5] += wz
        return v

    def set_gravity(self, direction: np.ndarray) -> None:
        """The apparent gravity in the base frame, as a unit direction: gravity less the base's
        acceleration, so that compensation and the wrist's Newton–Euler hold on an accelerating
        base."""
        np.multiply(GRAVITY, direction, out=self._gravity)

    def hand_motion(
        self, dq: np.ndarray, ddq: np.ndarray, gravity: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The hand's spatial velocity and its acceleration less gravity, both in the hand
        frame: what the wrist sensor's Newton–Euler needs. `gravity` is the unit direction in
        the base frame, from the robot's own sensors."""
        J = self.hand_J
        a = J.dot(ddq) + self.hand_dJ.dot(dq)
        a[:3] -= (GRAVITY * gravity).dot(self.base_R_hand)
        return J.dot(dq), a
