"""The arms a robot may be: each read from its own URDF, its limits from the URDF's own values,
and every missing part refused in one line naming it."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from swarm.arms import ARMS, ArmError, arm, arm_names, describe, model, spec_of, urdf_text
from swarm.robot_description import TORQUE_LIMITS, VELOCITY_LIMITS


def urdf_limits(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Effort and velocity limits of the arm's joints, read from its URDF file with a plain XML
    parser (not Pinocchio), base to tip."""
    root = ET.fromstring(urdf_text(name, ARMS[name]))
    joints = {j.get("name"): j.find("limit") for j in root.findall("joint")}  # not transmissions' joints
    lim = [joints[j] for j in ARMS[name].joints]
    return np.array([float(x.get("effort")) for x in lim]), np.array([float(x.get("velocity")) for x in lim])


@pytest.mark.parametrize("name,n", [("panda", 7), ("xarm7", 7), ("ur5", 6), ("kinova", 6)])
def test_each_arm_is_read_from_its_own_urdf(name, n):
    a, m = arm(name), model(name)
    assert a.n == n and m.nq == n and m.nv == n and a.redundant == (n > 6)
    effort, velocity = urdf_limits(name)
    np.testing.assert_array_equal(a.torque_limits, effort)
    np.testing.assert_array_equal(a.velocity_limits, velocity)
    assert (a.upper > a.lower).all() and a.moving_mass > 3.0
    assert m.existFrame(a.spec.flange) and m.existFrame(a.spec.tcp)
    assert all(m.inertias[m.getJointId(j)].mass > 0 for j in a.spec.joints)


def test_the_pandas_limits_are_the_ones_the_project_has_used():
    a = arm("panda")
    np.testing.assert_array_equal(a.torque_limits, TORQUE_LIMITS)
    np.testing.assert_allclose(a.velocity_limits, VELOCITY_LIMITS, atol=5e-3)


def test_a_continuous_joint_is_read_as_revolute_over_its_urdf_range():
    a = arm("kinova")  # joints 1, 4 and 6 are continuous in its URDF
    assert a.lower[0] == pytest.approx(-2 * np.pi, abs=1e-6) and a.upper[0] == pytest.approx(
        2 * np.pi, abs=1e-6
    )
    assert model("kinova").nq == 6  # not cos/sin pairs


def test_an_unknown_model_is_refused_in_one_line_naming_the_known_ones():
    with pytest.raises(ArmError) as e:
        spec_of("iiwa")
    assert str(e.value) == f"unknown robot model 'iiwa' (known: {', '.join(arm_names())})"
    assert "\n" not in str(e.value)


def _broken(name: str, pattern: str, repl: str) -> str:
    text = urdf_text(name, ARMS[name])
    out, n = re.subn(pattern, repl, text, count=1, flags=re.S)
    assert n == 1, pattern
    return out


@pytest.mark.parametrize(
    "what,pattern,repl,says",
    [
        (
            "a joint",
            r'<joint name="joint7" type="revolute">',
            '<joint name="jointX" type="revolute">',
            "no joint 'joint7'",
        ),
        (
            "an effort limit",
            r'(<joint name="joint3" type="revolute">.*?<limit) effort="30"',
            r'\1 effort="0"',
            "joint 'joint3' has no effort limit",
        ),
        (
            "an inertia",
            r'(<link name="link5">.*?)<inertial>.*?</inertial>',
            r"\1",
            "the link moved by 'joint5' has no inertia",
        ),
    ],
)
def test_a_urdf_that_lacks_a_part_is_refused_naming_it(what, pattern, repl, says):
    text = _broken("xarm7", pattern, repl)
    with pytest.raises(ArmError) as e:
        describe("xarm7", ARMS["xarm7"], text)
    assert str(e.value).startswith("robot model xarm7: ") and says in str(e.value), (what, str(e.value))
    assert "\n" not in str(e.value)


def test_a_missing_urdf_file_is_one_line():
    spec = ARMS["ur5"]._replace(urdf="ur_description/urdf/ur7.urdf")
    with pytest.raises(
        ArmError, match=r"^robot model ur7: example-robot-data has no ur_description/urdf/ur7.urdf$"
    ):
        urdf_text("ur7", spec)


def test_a_part_the_spec_names_that_its_urdf_lacks_is_refused_naming_it():
    text = urdf_text("xarm7", ARMS["xarm7"])
    with pytest.raises(ArmError, match=r"^robot model xarm7: its URDF has no link 'link_tip'$"):
        describe("xarm7", ARMS["xarm7"]._replace(tcp="link_tip"), text)
    with pytest.raises(
        ArmError, match=r"^robot model xarm7: link 'link6' is not fixed beyond its last joint 'joint7'$"
    ):
        describe("xarm7", ARMS["xarm7"]._replace(sensor="link6"), text)
    with pytest.raises(ArmError, match=r"are not in chain order$"):
        describe(
            "xarm7", ARMS["xarm7"]._replace(joints=("joint2", "joint1", *ARMS["xarm7"].joints[2:])), text
        )
