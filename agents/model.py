"""The agent's own model of its robot: Pinocchio from the same URDF, 7 DoF, fingers locked, with
the agent's belief about its load share lumped into the hand (paper eq. 1)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from swarm.robot_description import HAND_LINK, PANDA_FINGER_JOINTS, TCP_LINK, panda_urdf_path


def panda_model() -> pin.Model:
    """The 7-DoF arm: fingers locked at zero, their mass merged into the hand."""
    full = pin.buildModelFromUrdf(str(panda_urdf_path()))
    lock = [full.getJointId(j) for j in PANDA_FINGER_JOINTS]
    return pin.buildReducedModel(full, lock, pin.neutral(full))


class RobotModel:
    """Per-tick kinematics and dynamics of one arm, computed once and shared by every law.

    Frames follow pinocchio: `base_*` quantities are in the robot's base frame (link0);
    `base_J_tcp` is the 6×7 TCP Jacobian in LOCAL_WORLD_ALIGNED, i.e. [linear; angular].
    """

    def __init__(self, share_mass: float = 0.0, share_com=(0.0, 0.0, 0.0), time_variation=False):
        self.model = panda_model()
        self.time_variation = time_variation
        self._arm_inertia = self.model.inertias[self.model.njoints - 1].copy()
        self.data = self.model.createData()
        self.tcp = self.model.getFrameId(TCP_LINK)
        self.hand = self.model.getFrameId(HAND_LINK)
        self.set_share(share_mass, share_com)
        self.hand_inertia = self._beyond_sensor_inertia()
        self.base_J_tcp = np.zeros((6, 7))
        self.base_dJ_tcp = np.zeros((6, 7))
        self._lower = np.tril_indices(7, -1)

    def _beyond_sensor_inertia(self) -> pin.Inertia:
        """Inertia of what the wrist sensor carries (hand and fingers), in the hand frame."""
        m = self.model
        last = m.njoints - 1
        joint_T_hand = m.frames[self.hand].placement
        total = pin.Inertia.Zero()
        for f in m.frames:  # inertias of fixed links live on their FIXED_JOINT frames
            if f.parentJoint == last and f.type == pin.FrameType.FIXED_JOINT and f.inertia.mass > 0:
                hand_T_f = joint_T_hand.actInv(f.placement)
                if f.name.startswith(("panda_hand", "panda_finger")):
                    total += hand_T_f.act(f.inertia)
        return total

    def sensor_side_inertia(self) -> pin.Inertia:
        """Hand, fingers and the believed load share, in the hand (sensor) frame."""
        hand_T_tcp = self.model.frames[self.hand].placement.actInv(self.model.frames[self.tcp].placement)
        share = pin.Inertia(self.share_mass, self.share_com, np.zeros((3, 3)))
        return self.hand_inertia + hand_T_tcp.act(share)

    def set_share(self, mass: float, tcp_com) -> None:
        """Lump a point mass `mass` at `tcp_com` (TCP frame) into the last link (eq. 1)."""
        self.share_mass, self.share_com = float(mass), np.asarray(tcp_com, dtype=float).copy()
        last = self.model.njoints - 1
        joint_T_tcp = self.model.frames[self.tcp].placement
        share = pin.Inertia(self.share_mass, joint_T_tcp.act(self.share_com), np.zeros((3, 3)))
        self.model.inertias[last] = self._arm_inertia + share

    def update(self, q: np.ndarray, dq: np.ndarray) -> None:
        """M, C, g, TCP pose and Jacobian at (q, dq): one pass of pinocchio's computeAllTerms."""
        m, d = self.model, self.data
        pin.computeAllTerms(m, d, q, dq)  # M (upper triangle), nle, g, joint Jacobians, kinematics
        pin.updateFramePlacement(m, d, self.tcp)
        pin.updateFramePlacement(m, d, self.hand)
        M = d.M
        M[self._lower] = M.T[self._lower]
        self.base_J_tcp = pin.getFrameJacobian(m, d, self.tcp, pin.LOCAL_WORLD_ALIGNED)
        if self.time_variation:
            pin.computeJointJacobiansTimeVariation(m, d, q, dq)
            self.base_dJ_tcp = pin.getFrameJacobianTimeVariation(m, d, self.tcp, pin.LOCAL_WORLD_ALIGNED)

    @property
    def M(self) -> np.ndarray:
        return self.data.M

    @property
    def nle(self) -> np.ndarray:
        """C(q, q̇) q̇ + g(q)."""
        return self.data.nle

    @property
    def gravity(self) -> np.ndarray:
        return self.data.g

    @property
    def base_T_tcp(self) -> pin.SE3:
        return self.data.oMf[self.tcp]

    @property
    def base_T_hand(self) -> pin.SE3:
        return self.data.oMf[self.hand]
