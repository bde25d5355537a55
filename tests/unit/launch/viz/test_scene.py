"""What a frame shows besides the world (launch/viz/scene.py): the text's size and layout, the
leader's arrows on the load's surface, the hands' colours. Frames themselves: test_render.py."""

from __future__ import annotations

import numpy as np
import pytest

from launch.viz import scene


def test_font_scale_grows_with_the_frame():
    assert scene.font_scale(540) == 150 and scene.font_scale(120) == 50 and scene.font_scale(1080) == 300
    assert scene.font_scale(2160) == 300 and scene.font_scale(16) == 50


def test_line_box_and_the_arrows_sit_on_the_load_surface():
    box = (np.zeros(3), np.eye(3), np.array([0.7, 0.25, 0.03]))
    assert scene.line_box(np.zeros(3), np.array([1.0, 0, 0]), *box) == pytest.approx((-0.7, 0.7))
    assert scene.line_box(np.array([0, 1.0, 0]), np.array([1.0, 0, 0]), *box) is None
    tail, head = scene.force_arrow(np.zeros(3), np.array([20.0, 0, 0]), box)
    np.testing.assert_allclose(head, [-0.7, 0, 0])  # the force pushes in at the -x end
    np.testing.assert_allclose(tail, [-0.9, 0, 0])  # 0.01 m/N
    tail, head = scene.force_arrow(np.zeros(3), np.array([0, 0, -1000.0]), box)
    assert np.linalg.norm(head - tail) == pytest.approx(scene.FORCE_ARROW_MAX)
    tail, head = scene.torque_arrow(np.zeros(3), np.array([3.0, 0, 0]), box)
    np.testing.assert_allclose(tail, [0.7, 0, 0])
    np.testing.assert_allclose(head, [0.85, 0, 0])  # 0.05 m/N·m
    assert scene.force_arrow(np.zeros(3), np.array([0.01, 0, 0]), box) is None
    assert scene.torque_arrow(np.zeros(3), np.zeros(3), box) is None
    R = np.array([[0, -1.0, 0], [1, 0, 0], [0, 0, 1]])  # turned 90° about z
    _, head = scene.force_arrow(np.zeros(3), np.array([0, 5.0, 0]), (np.zeros(3), R, box[2]))
    np.testing.assert_allclose(head, [0, -0.7, 0], atol=1e-12)


def test_hand_colours_by_context_and_stop():
    assert scene.context_rgba(0, False) != scene.context_rgba(1, False)
    assert scene.context_rgba(len(scene.CONTEXT_RGBA), False) == scene.context_rgba(0, False)
    assert scene.context_rgba(1, True) == scene.STOPPED_RGBA


def _state(n: int = 2, t: float = 12.345, wrench=(0.0,) * 6, contexts=None, stopped=None) -> scene.FrameState:
    return scene.FrameState(
        t,
        np.zeros(3),
        np.zeros((0, 3)),
        np.zeros((0, 4)),
        np.array(wrench, float),
        np.zeros(3),
        np.array(contexts or [0] * n),
        np.array(stopped or [False] * n),
    )


def test_overlay_and_legend_text():
    assert scene.overlay_text(_state()) == "t = 12.35 s"
    assert scene.overlay_text(_state(wrench=(3, 4, 0, 0, 0, 2))) == "t = 12.35 s\nleader 5.0 N, 2.00 Nm"
    assert scene.overlay_text(_state(wrench=(3, 4, 0, 0, 0, 2)), leader=False) == "t = 12.35 s"
    two = _state(contexts=[0, 1], stopped=[False, True])
    assert scene.legend_text(two) == "r0 context 0\nr1 STOPPED"
    assert scene.legend_text(two, per_line=2) == "r0 context 0   r1 STOPPED"


def test_text_only_where_there_is_room():
    assert scene.overlay_layout(120, 18, 4) == (False, 0)  # the time only
    assert scene.overlay_layout(240, 18, 4) == (True, 0)
    assert scene.overlay_layout(540, 28, 4) == (True, 1)
    assert scene.overlay_layout(540, 28, 16) == (True, 4)  # room for 5 lines: 4 robots a line
    assert scene.overlay_layout(540, 28, 0) == (True, 0)
