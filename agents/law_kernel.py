"""The decoupled law's arithmetic, compiled (numba; issue 13, docs/control-law.md).

Pinocchio computes the model quantities (M, C q̇ + g, J, J̇, the frames); these kernels do the
per-tick linear algebra of the law on those arrays in one call each, with small solvers of their
own: Cholesky for the symmetric positive definite inertias (Λ_x⁻¹ = J_t M⁻¹ J_tᵀ and
Λ_ν = ZᵀMZ), LU with partial pivoting for the k×k block J_m of Ott's basis. numba's `@` and
`np.linalg` would need SciPy's BLAS; loops over 7×7 arrays are as fast here.

Each kernel is compiled once and cached on disk (`cache=True`); agents/kernel_cache.py makes
them ready, once per machine, before an agent's first tick.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _mm(A: np.ndarray, B: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    n, k = A.shape
    m = B.shape[1]
    C = np.zeros((n, m))
    for i in range(n):
        for p in range(k):
            a = A[i, p]
            for j in range(m):
                C[i, j] += a * B[p, j]
    return C


@njit(cache=True, nogil=True)
def _mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:  # pragma: no cover
    n, k = A.shape
    y = np.zeros(n)
    for i in range(n):
        t = 0.0
        for p in range(k):
            t += A[i, p] * x[p]
        y[i] = t
    return y


@njit(cache=True, nogil=True)
def _copy(src: np.ndarray, dst: np.ndarray) -> None:  # pragma: no cover
    """dst = src for two n×m arrays (a loop: a slice assignment would compile numba's shape
    error message, seconds of compile time)."""
    n, m = src.shape
    for i in range(n):
        for j in range(m):
            dst[i, j] = src[i, j]


@njit(cache=True, nogil=True)
def chol_solve(A: np.ndarray, B: np.ndarray) -> np.ndarray:  # pragma: no cover
    """X with A X = B, for A (n×n) symmetric positive definite and B (n×m): Cholesky."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = A[j, j]
        for p in range(j):
            s -= L[j, p] * L[j, p]
        if not s > 0.0:
            raise FloatingPointError("matrix not positive definite")
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            t = A[i, j]
            for p in range(j):
                t -= L[i, p] * L[j, p]
            L[i, j] = t / L[j, j]
    m = B.shape[1]
    X = np.empty((n, m))
    y = np.empty(n)
    for c in range(m):
        for i in range(n):
            t = B[i, c]
            for p in range(i):
                t -= L[i, p] * y[p]
            y[i] = t / L[i, i]
        for i in range(n - 1, -1, -1):
            t = y[i]
            for p in range(i + 1, n):
                t -= L[p, i] * X[p, c]
            X[i, c] = t / L[i, i]
    return X


@njit(cache=True, nogil=True)
def lu_solve(A: np.ndarray, B: np.ndarray) -> np.ndarray:  # pragma: no cover
    """X with A X = B, for A (n×n) and B (n×m): LU with partial pivoting."""
    n = A.shape[0]
    LU = A.copy()
    piv = np.arange(n)
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(LU[i, k]) > abs(LU[p, k]):
                p = i
        if LU[p, k] == 0.0:
            raise FloatingPointError("singular matrix")
        if p != k:
            for j in range(n):
                t = LU[k, j]
                LU[k, j] = LU[p, j]
                LU[p, j] = t
            t2 = piv[k]
            piv[k] = piv[p]
            piv[p] = t2
        for i in range(k + 1, n):
            LU[i, k] /= LU[k, k]
            f = LU[i, k]
            for j in range(k + 1, n):
                LU[i, j] -= f * LU[k, j]
    m = B.shape[1]
    X = np.empty((n, m))
    y = np.empty(n)
    for c in range(m):
        for i in range(n):
            t = B[piv[i], c]
            for p in range(i):
                t -= LU[i, p] * y[p]
            y[i] = t
        for i in range(n - 1, -1, -1):
            t = y[i]
            for p in range(i + 1, n):
                t -= LU[i, p] * X[p, c]
            X[i, c] = t / LU[i, i]
    return X


@njit(cache=True, nogil=True)
def ott_basis(Jt: np.ndarray, perm: np.ndarray, k: int) -> np.ndarray:  # pragma: no cover
    """Z = P [J_m⁻¹ J_r; −I] (7×(7−k)): Ott's basis of null(J_t) for the column split `perm`
    (the k columns of J_m first)."""
    n = Jt.shape[1]
    r = n - k
    Z = np.zeros((n, r))
    for b in range(r):
        Z[perm[k + b], b] = -1.0
    if k:
        Jm = np.empty((k, k))
        Jr = np.empty((k, r))
        for i in range(k):
            for c in range(k):
                Jm[i, c] = Jt[i, perm[c]]
            for c in range(r):
                Jr[i, c] = Jt[i, perm[k + c]]
        Zm = lu_solve(Jm, Jr)
        for a in range(k):
            for b in range(r):
                Z[perm[a], b] = Zm[a, b]
    return Z


@njit(cache=True, nogil=True)
def null_basis(
    Jt: np.ndarray, M: np.ndarray, perm: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """Ott's basis of null(J_t) for the column split `perm` (the k columns of J_m first):
    Z = P [J_m⁻¹ J_r; −I] (7×(7−k)), Λ_ν = ZᵀMZ and Z# = Λ_ν⁻¹ZᵀM (agents/nullspace.py)."""
    Z = ott_basis(Jt, perm, k)
    ZtM = _mm(Z.T, M)
    Lam = _mm(ZtM, Z)
    Zpinv = chol_solve(Lam, ZtM)
    return Z, Lam, Zpinv


@njit(cache=True, nogil=True)
def self_motion(
    J: np.ndarray,
    M: np.ndarray,
    perm: np.ndarray,
    q0: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    k: float,
    d: float,
) -> np.ndarray:  # pragma: no cover
    """τ_self: the posture impedance on the 1-D self-motion of a 6×7 J (agents/baselines.py,
    `SelfMotion`): n = P [J_m⁻¹ J_r; −1], ν = nᵀMq̇ / nᵀMn, τ = M n (k nᵀ(q0 − q) − D ν) / nᵀMn.
    A 6×6 J (a non-redundant arm) has no self-motion: τ_self = 0."""
    rows, joints = J.shape  # 6 (a variable: a literal 6 would compile a second ott_basis)
    out = np.zeros(joints)
    if joints <= rows:
        return out
    n = ott_basis(J, perm, rows)[:, 0]
    Mn = _mv(M, n)
    nMn = 0.0
    pos = 0.0
    vel = 0.0
    for i in range(joints):
        nMn += n[i] * Mn[i]
        pos += n[i] * (q0[i] - q[i])
        vel += Mn[i] * dq[i]
    f = k * pos - d * vel / nMn
    g = f / nMn
    for i in range(joints):
        out[i] = Mn[i] * g
    return out


# the law's constant vectors, rows of `gains6` (6,) and `gains7` (7,), and its scalars
DEADBAND, DX, KN, DN, FOLLOW, GAMMA_KE, DM_LIN = range(7)  # rows of gains6 (6 each)
KV, Q0, POSTURE_Q0 = range(3)  # rows of gains7: K_v, the null origin's q, the posture's q0
ALPHA, DT, BV, D_SELF, K_POSTURE, D_POSTURE, DAMP_BELOW, DAMP_MAX = range(8)  # entries of scalars


@njit(cache=True, nogil=True)
def min_eigenvalue(A: np.ndarray) -> float:  # pragma: no cover
    """The smallest eigenvalue of a small symmetric A (k×k), by cyclic Jacobi rotations (k ≤ 6:
    a few sweeps of at most 15 rotations each)."""
    k = A.shape[0]
    if k == 0:
        return np.inf
    B = A.copy()
    for _ in range(12):
        off = 0.0
        for p in range(k):
            for q in range(p + 1, k):
                off += B[p, q] * B[p, q]
        if off < 1e-24:
            break
        for p in range(k):
            for q in range(p + 1, k):
                if B[p, q] == 0.0:
                    continue
                theta = (B[q, q] - B[p, p]) / (2.0 * B[p, q])
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
                c = 1.0 / np.sqrt(t * t + 1.0)
                sn = t * c
                for r in range(k):  # B ← Bᵀ-rotation: columns p, q then rows p, q
                    bp, bq = B[r, p], B[r, q]
                    B[r, p] = c * bp - sn * bq
                    B[r, q] = sn * bp + c * bq
                for r in range(k):
                    bp, bq = B[p, r], B[q, r]
                    B[p, r] = c * bp - sn * bq
                    B[q, r] = sn * bp + c * bq
    out: float = B[0, 0]
    for i in range(1, k):
        out = min(out, B[i, i])
    return out


@njit(cache=True, nogil=True)
def task_damping(A: np.ndarray, below: float, most: float) -> float:  # pragma: no cover
    """λ² of the damped task inverse (A + λ²I)⁻¹ of Λ_x⁻¹ = A (docs/control-law.md, "Near a
    singularity"): 0 while A's smallest eigenvalue μ is at least `below`, rising to `most` as μ
    falls to 0, λ² = most (1 − (μ/below)²) (the variable damping of damped least squares).
    `below` ≤ 0 turns it off."""
    if below <= 0.0:
        return 0.0
    mu = min_eigenvalue(A)
    if mu >= below:
        return 0.0
    r: float = max(mu, 0.0) / below
    return most * (1.0 - r * r)


@njit(cache=True, nogil=True)
def symmetrize(M: np.ndarray) -> None:  # pragma: no cover
    """Mirror the lower triangle of a C-order view onto its upper one, in place: Pinocchio's CRBA
    fills only the upper triangle of its column-major M, which is this view's lower one."""
    n = M.shape[0]
    for i in range(n):
        for j in range(i):
            M[j, i] = M[i, j]


@njit(cache=True, nogil=True)
def tcp_twists(
    J: np.ndarray, dJ: np.ndarray, dq: np.ndarray, base_twist: np.ndarray, p: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """The TCP's twist relative to the base (J q̇), relative to the world (adding the base's
    odometry [vx, vy, ω]: v + v_b + ω ẑ × p), and J̇ q̇; all base-frame axes
    (agents/model.py, `RobotModel.world_v_tcp`)."""
    base_v = _mv(J, dq)
    v = base_v.copy()
    vx, vy, wz = base_twist[0], base_twist[1], base_twist[2]
    v[0] += vx - wz * p[1]
    v[1] += vy + wz * p[0]
    v[5] += wz
    return base_v, v, _mv(dJ, dq)


@njit(cache=True, nogil=True)
def decoupled_law(
    J: np.ndarray,
    M: np.ndarray,
    dJ: np.ndarray,
    nle: np.ndarray,
    w: np.ndarray,
    base_twist: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    ddq: np.ndarray,
    base_p: np.ndarray,
    p0: np.ndarray,
    rot_err: np.ndarray,
    S: np.ndarray,
    P_null: np.ndarray,
    task_dt: np.ndarray,
    perm: np.ndarray,
    posture_perm: np.ndarray,
    Zpinv_prev: np.ndarray,
    gains6: np.ndarray,
    gains7: np.ndarray,
    scalars: np.ndarray,
    joint_null: bool,
    window: np.ndarray,
    model_error: np.ndarray,
    slot: int,
    tau: np.ndarray,
    Z: np.ndarray,
    Lam: np.ndarray,
    Zpinv: np.ndarray,
) -> None:  # pragma: no cover
    """One tick of the decoupled law (agents/controller.py, `DecoupledController`), compensation
    included: τ = J_tᵀF_x + Z#ᵀF_ν + τ_self + C q̇ + g, with F_x of eq. 2 and F_ν of eqs. 3 and 4,
    written into `tau`; the tick's Z, Λ_ν and Z# go into `Z`, `Lam` and `Zpinv`.

    Args:
        J, dJ: (6, 7) the TCP Jacobian and its time variation, base frame (LOCAL_WORLD_ALIGNED).
        M: (7, 7) the joint inertia; nle: (7,) C q̇ + g.
        w: (6,) the estimated wrench (base axes); base_twist: (3,) the base's odometry
            [vx, vy, ω], own frame (zero for a fixed base).
        q, dq, ddq: (7,) the joints' position, velocity and filtered acceleration.
        base_p: (3,) the TCP's position; p0: (3,) the null origin's; rot_err: (3,) the SO(3)
            log of the orientation error from the null origin (all base frame).
        S: (k, 6) the selection; P_null: (6, 6) I − SᵀS; task_dt: (6, 6) SᵀS Δt of eq. 9's
            window slot.
        perm, posture_perm: (7,) the column splits of the task's and the self-motion's Ott bases.
        Zpinv_prev: (7 − k, 7) last tick's Z#.
        gains6, gains7, scalars: the constants, rows and entries named above.
        joint_null: the paper's joint-space null stiffness (eq. 3 with K_v).
        window: (n, 6) eq. 9's sliding window of task-motion mismatch; model_error: (2, 6) its
            sum and γ K_e x̃; slot: the window slot to fill this tick, −1 for none (it runs at
            100 Hz).
    """
    k = S.shape[0]
    base_v, v, dJdq = tcp_twists(J, dJ, dq, base_twist, base_p)
    alpha, dt = scalars[ALPHA], scalars[DT]
    deadband, Dx = gains6[DEADBAND], gains6[DX]
    if slot >= 0:  # γ K_e x̃ of eq. 9: the motion the lower-bound wrench predicts, less the actual
        Jddq = _mv(J, ddq)
        follow, dm = gains6[FOLLOW], gains6[DM_LIN]
        err = np.empty(6)
        for i in range(6):
            bound = deadband[i] + dm[i] * abs(Jddq[i] + dJdq[i])
            w_min = w[i] - min(max(w[i], -bound), bound)
            err[i] = follow[i] * w_min - v[i]
        mismatch = _mv(task_dt, err)
        total, gKx, gKe = model_error[0], model_error[1], gains6[GAMMA_KE]
        for i in range(6):
            total[i] += mismatch[i] - window[slot, i]
            window[slot, i] = mismatch[i]
            gKx[i] = gKe[i] * total[i]
    gamma_Ke_x = model_error[1]
    Jt = _mm(S, J)
    # M⁻¹J_tᵀ by Cholesky: Λ_x⁻¹ = J_t M⁻¹ J_tᵀ, the leak's J_t M⁻¹
    MinvJtT = chol_solve(M, np.ascontiguousarray(Jt.T))
    A = _mm(Jt, MinvJtT)
    # task force (eq. 2): assist, damping, the model-error spring, task Coriolis, the leak
    u = np.empty(6)
    for i in range(6):
        wf = w[i] - min(max(w[i], -deadband[i]), deadband[i])
        u[i] = alpha * wf - Dx[i] * v[i] + gamma_Ke_x[i]
    F_x = _mv(S, u)
    rhs = np.empty((k, 1))
    leak = _mv(MinvJtT.T, _mv(J.T, _mv(P_null, w)))
    sd = _mv(S, dJdq)
    for i in range(k):
        rhs[i, 0] = sd[i] + leak[i]
    if k:
        damp = task_damping(A, scalars[DAMP_BELOW], scalars[DAMP_MAX])
        if damp > 0.0:  # near a singularity: a bounded Λ_x
            for i in range(k):
                A[i, i] += damp
        lam_rhs = chol_solve(A, rhs)
        for i in range(k):
            F_x[i] -= lam_rhs[i, 0]
    # null space (eqs. 3, 4)
    Z_, Lam_, Zpinv_ = null_basis(Jt, M, perm, k)
    _copy(Z_, Z)
    _copy(Lam_, Lam)
    _copy(Zpinv_, Zpinv)
    joints = J.shape[1]
    r = joints - k
    nu_bias = np.empty(r)  # Ż# q̇, backward difference
    for i in range(r):
        t = 0.0
        for j in range(joints):
            t += (Zpinv[i, j] - Zpinv_prev[i, j]) * dq[j]
        nu_bias[i] = t / dt
    Lam_nu_bias = _mv(Lam, nu_bias)
    F_nu = np.empty(r)
    if joint_null:
        Kv, q0, bv, d_self = gains7[KV], gains7[Q0], scalars[BV], scalars[D_SELF]
        stiff = np.empty(joints)
        for j in range(joints):
            stiff[j] = Kv[j] * (q0[j] - q[j])
        Zt_stiff, Zpinv_dq = _mv(Z.T, stiff), _mv(Zpinv, dq)
        for i in range(r):
            F_nu[i] = Zt_stiff[i] - bv * (Lam_nu_bias[i] + d_self * Zpinv_dq[i])
    else:
        Kn, Dn = gains6[KN], gains6[DN]
        W = np.empty(6)  # K_η η̃ − D_η v, with η̃ the pose error from the null origin
        for i in range(3):
            W[i] = Kn[i] * (p0[i] - base_p[i]) - Dn[i] * base_v[i]
            W[3 + i] = Kn[3 + i] * rot_err[i] - Dn[3 + i] * base_v[3 + i]
        ZtJtW = _mv(Z.T, _mv(J.T, _mv(P_null, W)))
        for i in range(r):
            F_nu[i] = ZtJtW[i] - Lam_nu_bias[i]
    tau_self = self_motion(
        J, M, posture_perm, gains7[POSTURE_Q0], q, dq, scalars[K_POSTURE], scalars[D_POSTURE]
    )
    a, b = _mv(Jt.T, F_x), _mv(Zpinv.T, F_nu)
    for i in range(joints):
        tau[i] = nle[i] + ((a[i] + b[i]) + tau_self[i])


def exercise() -> None:
    """Call every kernel once with the types the agent uses (compiles or loads each): every
    array C-contiguous, float64 or int64, writable (the decoder's arrays are)."""
    rng = np.random.default_rng(0)
    z6, z3 = np.zeros(6), np.zeros(3)
    for n in (6, 7):  # the same types: one compilation serves every arm
        A = rng.normal(size=(n, n))
        M = A.dot(A.T) + n * np.eye(n)
        J = rng.normal(size=(6, n))
        zn = np.zeros(n)
        perm = np.arange(n)
        symmetrize(M.copy())
        for k in (0, 3, 6):
            S = np.eye(6)[:k].copy()
            for joint_null in (False, True):
                decoupled_law(
                    J, M, J, zn, z6, z3, zn, zn, zn, z3, z3, z3, S, np.eye(6), np.eye(6), perm, perm,
                    np.zeros((n - k, n)), np.ones((7, 6)), np.ones((3, n)), np.full(8, 1e-3), joint_null,
                    np.zeros((5, 6)), np.zeros((2, 6)), 0 if joint_null else -1, np.zeros(n),
                    np.zeros((n, n - k)), np.zeros((n - k, n - k)), np.zeros((n - k, n)),
                )  # fmt: skip
            null_basis(J[:k].copy(), M, perm, k)
        self_motion(J, M, perm, zn, zn, zn, 1.0, 1.0)
    min_eigenvalue(np.eye(3))


KERNELS = (symmetrize, null_basis, self_motion, decoupled_law, min_eigenvalue)  # those called from Python
