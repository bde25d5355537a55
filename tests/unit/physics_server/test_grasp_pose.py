"""Each arm's grasp configuration by inverse kinematics (physics_server/grasp_pose.py)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from physics_server.build import tcp_offset
from physics_server.grasp_pose import grasp_pose
from swarm import arms
from swarm.robot_description import NEUTRAL_Q

PANDA_READY_TCP = tcp_offset(NEUTRAL_Q)  # the Panda's TCP in its ready pose, 0.31 m ahead, 0.49 m up


@pytest.mark.parametrize("name", ["panda", "xarm7", "ur5", "kinova"])
def test_each_arm_reaches_the_grasp_within_its_joint_ranges_pointing_down(name):
    g = grasp_pose(name, PANDA_READY_TCP)
    arm, model = arms.arm(name), arms.model(name)
    assert g.q.shape == (arm.n,) and (g.q >= arm.lower).all() and (g.q <= arm.upper).all()
    assert g.limit_margin_rad > 0.3  # not pressed against a joint limit
    data = model.createData()
    pin.framesForwardKinematics(model, data, g.q)
    T = data.oMf[model.getFrameId(arm.spec.tcp)]  # checked independently of the solver
    assert np.linalg.norm(T.translation - PANDA_READY_TCP) < 1e-5
    assert T.rotation[:, 2] @ np.array([0.0, 0.0, -1.0]) > np.cos(1e-5)
    assert g.position_error_m < 1e-5 and g.axis_error_rad < 1e-5


def test_the_pandas_grasp_is_its_ready_pose_up_to_the_free_turn():
    g = grasp_pose("panda", PANDA_READY_TCP)
    np.testing.assert_allclose(g.q[[1, 3, 5]], NEUTRAL_Q[[1, 3, 5]], atol=0.02)


def test_the_solution_is_deterministic():
    first, again = grasp_pose("xarm7", PANDA_READY_TCP), grasp_pose("xarm7", PANDA_READY_TCP)
    np.testing.assert_array_equal(first.q, again.q)


def test_an_unreachable_grasp_is_refused_in_one_line_saying_how_far():
    with pytest.raises(arms.ArmError) as e:
        grasp_pose("ur5", np.array([3.0, 0.0, 0.5]))
    msg = str(e.value)
    assert msg.startswith("robot model ur5 cannot reach its grasp at (3.00, 0.00, 0.50) m")
    assert "\n" not in msg
    assert "stays 2." in msg
