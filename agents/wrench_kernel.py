"""The wrist wrench estimate's per-tick arithmetic, compiled (numba; issue 13, docs/estimators.md).

One call per tick does what `WristWrench.update` describes: the low-pass of [f/t, q̇], q̈ from
the filtered q̇, the hand's motion, Newton–Euler for everything the sensor carries, the tare, and
the change to the TCP in base axes.

The hand's motion comes from the TCP's (Pinocchio's Jacobian J and its time variation J̇, base
frame, LOCAL_WORLD_ALIGNED), not from two more Pinocchio calls for the hand's own: with the TCP
at rotation R, twist [v; ω] = J q̇ and classical acceleration [a; α] = J q̈ + J̇ q̇ (base axes), its
LOCAL twist is [Rᵀv; Rᵀω] and its LOCAL spatial acceleration [Rᵀ(a − ω × v); Rᵀα]; the hand is
rigid with the TCP, so its own are those moved by the constant motion transform hand ← TCP
(agreeing with Pinocchio's hand Jacobians to 1e-14, tests/unit/agents/test_guiding_wrench.py).
The state (the filter, the tare) lives in the caller's arrays and is updated in place.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from agents.filters import low_pass
from agents.law_kernel import _mv
from agents.model import GRAVITY as G

OMEGA2_VXIV = 0.0625  # (0.25 rad/s)²: below it v ×* I v is under 0.03 N and skipped


@njit(cache=True, nogil=True)
def tare_step(x: np.ndarray, acc: np.ndarray, counts: np.ndarray) -> None:  # pragma: no cover
    """One sample through a tare, in place (agents/guiding_wrench.py, `Tare`): while taring, its
    running mean becomes the bias and the sample reads zero; after, the bias is subtracted.

    Args:
        x: (n,) the sample.
        acc: (2, n) the running sum, then the bias.
        counts: (3,) int: samples seen, samples to settle, samples to average.
    """
    k, skip, n = counts[0], counts[1], counts[2]
    if k < skip + n:
        if k >= skip:
            for i in range(x.shape[0]):
                acc[0, i] += x[i]
                acc[1, i] = acc[0, i] / (k - skip + 1)
        counts[0] = k + 1
        for i in range(x.shape[0]):
            x[i] = 0.0
    else:
        for i in range(x.shape[0]):
            x[i] -= acc[1, i]


@njit(cache=True, nogil=True)
def wrist_wrench(
    ft: np.ndarray,
    dq: np.ndarray,
    lp: np.ndarray,
    lp_a: float,
    lp_started: bool,
    dt: float,
    J: np.ndarray,
    dJ: np.ndarray,
    hand_X_tcp: np.ndarray,
    base_R_tcp: np.ndarray,
    tcp_R_hand: np.ndarray,
    gravity: np.ndarray,
    I6: np.ndarray,
    tare: np.ndarray,
    tare_k: np.ndarray,
    tcp_X_hand_force: np.ndarray,
    wrench: np.ndarray,
    ddq: np.ndarray,
) -> None:  # pragma: no cover (compiled)
    """One tick of `WristWrench` (agents/guiding_wrench.py), writing `wrench` (6, N and N·m at
    the TCP, base axes) and `ddq` (n, rad/s²), for an arm of n joints.

    Args:
        ft: (6,) the wrist reading, flange on hand, hand frame.
        dq: (n,) rad/s.
        lp: (2, 6 + n) the low-pass of [ft, q̇]: its output, then its last change.
        lp_a: the low-pass's coefficient.
        lp_started: False on the first sample (it sets the output).
        dt: the control period (s).
        J, dJ: (6, n) the TCP's Jacobian and its time variation, base frame (LOCAL_WORLD_ALIGNED).
        hand_X_tcp: (6, 6) a motion in the TCP frame to the hand frame (fixed).
        base_R_tcp: (3, 3) the TCP's orientation in the base frame.
        tcp_R_hand: (3, 3) the hand's orientation in the TCP frame (fixed).
        gravity: (3,) the apparent gravity direction, unit, base frame.
        I6: (6, 6) the spatial inertia the sensor carries, hand frame.
        tare: (2, 6) the tare's running sum, then its bias (hand frame).
        tare_k: (3,) int: samples seen, samples to settle, samples to average.
        tcp_X_hand_force: (6, 6) a force in the hand frame to the TCP frame.
    """
    n = dq.shape[0]
    x = np.empty(6 + n)
    for i in range(6):
        x[i] = ft[i]
    for i in range(n):
        x[6 + i] = dq[i]
    y, step = lp[0], lp[1]
    low_pass(x, y, step, lp_a, lp_started)
    for i in range(n):
        ddq[i] = step[6 + i] / dt  # the derivative of the filtered q̇
    # the hand's spatial velocity and its acceleration less gravity, hand frame (module doc)
    tv = _mv(J, dq)
    ta = _mv(J, ddq)
    adq = _mv(dJ, dq)
    for i in range(6):
        ta[i] += adq[i]
    w0, w1, w2 = tv[3], tv[4], tv[5]
    ta[0] -= w1 * tv[2] - w2 * tv[1]  # a − ω × v
    ta[1] -= w2 * tv[0] - w0 * tv[2]
    ta[2] -= w0 * tv[1] - w1 * tv[0]
    local_v = np.empty(6)
    local_a = np.empty(6)
    for i in range(3):
        v0 = 0.0
        v1 = 0.0
        a0 = 0.0
        a1 = 0.0
        for j in range(3):
            r = base_R_tcp[j, i]
            v0 += r * tv[j]
            v1 += r * tv[3 + j]
            a0 += r * ta[j]
            a1 += r * ta[3 + j]
        local_v[i], local_v[3 + i], local_a[i], local_a[3 + i] = v0, v1, a0, a1
    v = _mv(hand_X_tcp, local_v)
    a = _mv(hand_X_tcp, local_a)
    base_R_hand = np.zeros((3, 3))
    for i in range(3):
        for p in range(3):
            r = base_R_tcp[i, p]
            for j in range(3):
                base_R_hand[i, j] += r * tcp_R_hand[p, j]
    for j in range(3):
        g = 0.0
        for i in range(3):
            g += G * gravity[i] * base_R_hand[i, j]
        a[j] -= g
    # Newton–Euler: f_ext = I (a − a_g) + v ×* I v − f_sensor
    f = _mv(I6, a)
    for i in range(6):
        f[i] -= y[i]
    if v[3] * v[3] + v[4] * v[4] + v[5] * v[5] > OMEGA2_VXIV:
        h = _mv(I6, v)  # momentum [linear; angular]
        w0, w1, w2 = v[3], v[4], v[5]
        f[0] += w1 * h[2] - w2 * h[1]
        f[1] += w2 * h[0] - w0 * h[2]
        f[2] += w0 * h[1] - w1 * h[0]
        f[3] += w1 * h[5] - w2 * h[4] + v[1] * h[2] - v[2] * h[1]
        f[4] += w2 * h[3] - w0 * h[5] + v[2] * h[0] - v[0] * h[2]
        f[5] += w0 * h[4] - w1 * h[3] + v[0] * h[1] - v[1] * h[0]
    tare_step(f, tare, tare_k)  # a sensor bias is constant in the sensor's own frame
    f = _mv(tcp_X_hand_force, f)  # about the TCP, TCP frame
    for i in range(3):  # base axes
        t0 = 0.0
        t1 = 0.0
        for j in range(3):
            t0 += base_R_tcp[i, j] * f[j]
            t1 += base_R_tcp[i, j] * f[3 + j]
        wrench[i] = t0
        wrench[3 + i] = t1


def exercise() -> None:
    """Call every kernel once with the agent's types (compiles or loads each)."""
    z6 = np.zeros(6)
    base_R_tcp = np.asfortranarray(np.eye(3))  # a rotation as Pinocchio's SE3 gives it: column-major
    for n in (6, 7):  # the same types: one compilation serves every arm
        wrist_wrench(
            z6, np.zeros(n), np.zeros((2, 6 + n)), 0.5, False, 1e-3, np.eye(6, n), np.eye(6, n), np.eye(6),
            base_R_tcp, np.eye(3),
            np.array([0.0, 0.0, -1.0]), np.eye(6), np.zeros((2, 6)), np.zeros(3, dtype=np.int64), np.eye(6),
            np.zeros(6), np.zeros(n),
        )  # fmt: skip
    tare_step(z6, np.zeros((2, 6)), np.zeros(3, dtype=np.int64))


KERNELS = (wrist_wrench, tare_step)
