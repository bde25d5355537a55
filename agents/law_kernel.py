"""The decoupled law's arithmetic, compiled (numba; issue 13, docs/control-law.md).

Pinocchio computes the model quantities (M, M⁻¹, J, J̇q̇, the frames); these kernels do the
per-tick linear algebra of the law on those arrays in one call each, with small solvers of their
own: Cholesky for the symmetric positive definite inertias (Λ_x⁻¹ = J_t M⁻¹ J_tᵀ and
Λ_ν = ZᵀMZ), LU with partial pivoting for the k×k block J_m of Ott's basis. numba's `@` and
`np.linalg` would need SciPy's BLAS; loops over 7×7 arrays are as fast here.

Compilation: each kernel is compiled once and cached on disk (`cache=True`). `warm()` compiles
(or loads) every kernel under an exclusive file lock beside the cache, then leaves a marker; a
process that finds the marker loads without the lock. So N agents started at once on a cold
cache compile once, not N times at once (numba's cache is not safe against concurrent writers:
numba/numba#4807, #10128).
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import time
from pathlib import Path
from typing import NamedTuple

import numba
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
    `SelfMotion`): n = P [J_m⁻¹ J_r; −1], ν = nᵀMq̇ / nᵀMn, τ = M n (k nᵀ(q0 − q) − D ν) / nᵀMn."""
    n = ott_basis(J, perm, 6)[:, 0]
    Mn = _mv(M, n)
    nMn = 0.0
    pos = 0.0
    vel = 0.0
    for i in range(7):
        nMn += n[i] * Mn[i]
        pos += n[i] * (q0[i] - q[i])
        vel += Mn[i] * dq[i]
    f = k * pos - d * vel / nMn
    return Mn * (f / nMn)


@njit(cache=True, nogil=True)
def decoupled_law(
    J: np.ndarray,
    S: np.ndarray,
    M: np.ndarray,
    Minv: np.ndarray,
    dJdq: np.ndarray,
    w: np.ndarray,
    v: np.ndarray,
    q: np.ndarray,
    dq: np.ndarray,
    deadband: np.ndarray,
    alpha: float,
    Dx: np.ndarray,
    gamma_Ke_x: np.ndarray,
    P_null: np.ndarray,
    perm: np.ndarray,
    Zpinv_prev: np.ndarray,
    dt: float,
    joint_null: bool,
    Kv: np.ndarray,
    q0: np.ndarray,
    bv: float,
    d_self: float,
    null_err: np.ndarray,
    Kn: np.ndarray,
    Dn: np.ndarray,
    base_v: np.ndarray,
    tau_self: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """The decoupled law without compensation (agents/controller.py, `DecoupledController._law`):
    J_tᵀF_x + Z#ᵀF_ν + τ_self, with F_x of eq. 2 and F_ν of eqs. 3 and 4. Returns it with the
    tick's Z, Λ_ν and Z#."""
    k = S.shape[0]
    Jt = _mm(S, J)
    JtMinv = _mm(Jt, Minv)
    A = _mm(JtMinv, Jt.T)  # Λ_x⁻¹
    # task force (eq. 2): assist, damping, the model-error spring, task Coriolis, the leak
    u = np.empty(6)
    for i in range(6):
        wf = w[i] - min(max(w[i], -deadband[i]), deadband[i])
        u[i] = alpha * wf - Dx[i] * v[i] + gamma_Ke_x[i]
    F_x = _mv(S, u)
    rhs = np.empty((k, 1))
    leak = _mv(JtMinv, _mv(J.T, _mv(P_null, w)))
    sd = _mv(S, dJdq)
    for i in range(k):
        rhs[i, 0] = sd[i] + leak[i]
    if k:
        lam_rhs = chol_solve(A, rhs)
        for i in range(k):
            F_x[i] -= lam_rhs[i, 0]
    # null space (eqs. 3, 4)
    Z, Lam, Zpinv = null_basis(Jt, M, perm, k)
    nu_bias = _mv(Zpinv - Zpinv_prev, dq) / dt  # Ż# q̇, backward difference
    if joint_null:
        F_nu = _mv(Z.T, Kv * (q0 - q)) - bv * (_mv(Lam, nu_bias) + d_self * _mv(Zpinv, dq))
    else:
        W_null = _mv(P_null, Kn * null_err - Dn * base_v)
        F_nu = _mv(Z.T, _mv(J.T, W_null)) - _mv(Lam, nu_bias)
    out = _mv(Jt.T, F_x) + _mv(Zpinv.T, F_nu) + tau_self
    return out, Z, Lam, Zpinv


# --- compiling once -------------------------------------------------------------------------------
def _cache_key() -> str:
    """What a compiled cache depends on: this module's source and its time stamp (numba's own
    index checks it), numba's version, the CPU."""
    src = Path(__file__).read_bytes() + str(os.stat(__file__).st_mtime_ns).encode()
    h = hashlib.sha256(src + numba.__version__.encode() + os.uname().machine.encode())
    return h.hexdigest()[:16]


def _cache_dir() -> Path:
    """Where the lock and the marker go: beside numba's cache (the module's __pycache__), or, if
    that cannot be written (an installed package), a folder of the user's."""
    if os.environ.get("NUMBA_CACHE_DIR"):  # numba caches there instead
        return Path(os.environ["NUMBA_CACHE_DIR"])
    folder = Path(__file__).resolve().parent / "__pycache__"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if os.access(folder, os.W_OK):
            return folder
    except OSError:
        pass
    return Path.home() / ".cache" / "force-swarm"


def _exercise() -> None:
    """Call every kernel once with the types the agent uses (compiles or loads each)."""
    rng = np.random.default_rng(0)
    A = rng.normal(size=(7, 7))
    M = A.dot(A.T) + 7.0 * np.eye(7)  # C order: the callers pass every array C-contiguous
    J = rng.normal(size=(6, 7))
    z7, z6 = np.zeros(7), np.zeros(6)
    frozen = np.zeros(7)  # q and q̇ straight from the decoder are read-only views of the message
    frozen.flags.writeable = False
    perm = np.arange(7)
    for q in (z7, frozen):
        for k in (0, 3, 6):
            S = np.eye(6)[:k].copy()
            decoupled_law(
                J, S, M, np.linalg.inv(M), z6, z6, z6, q, q, z6, 1.0, np.ones(6), z6, np.eye(6), perm,
                np.zeros((7 - k, 7)), 1e-3, k == 3, z7, z7, 1.0, 1.0, z6, z6, z6, z6, z7,
            )  # fmt: skip
        self_motion(J, M, perm, z7, q, q, 1.0, 1.0)
    for k in (0, 3, 6):
        null_basis(J[:k].copy(), M, perm, k)


class Warmed(NamedTuple):
    """How this process got its kernels ready."""

    seconds: float
    # this process filled the cache under the lock (compiling whatever numba had not cached);
    # else it loaded what another process had filled
    filled: bool


def warm(timeout_s: float = 600.0) -> Warmed:
    """Make every kernel ready in this process. If this cache was compiled already (its marker
    exists), load without waiting; else compile under an exclusive lock, so that processes
    starting together compile once and the others then load. Called again, it returns how the
    first call went."""
    global _warmed
    if _warmed is not None:
        return _warmed
    t0 = time.perf_counter()
    filled = False
    folder = _cache_dir()
    marker = folder / f"law_kernel.{_cache_key()}.ready"
    jit = not getattr(numba.config, "DISABLE_JIT", False)  # (plain Python: nothing to cache)
    if not marker.exists() and jit:
        folder.mkdir(parents=True, exist_ok=True)
        with open(folder / "law_kernel.lock", "a") as lock:
            deadline = time.monotonic() + timeout_s
            while True:
                try:
                    fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() > deadline:
                        what = f"the kernel cache lock {lock.name} was held for {timeout_s:g} s"
                        raise TimeoutError(what) from None
                    time.sleep(0.05)
            try:
                if not marker.exists():  # nobody compiled it while this process waited
                    _exercise()
                    marker.touch()
                    filled = True
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)
    _exercise()  # loads (a no-op when it just compiled)
    for kernel in KERNELS:  # from now on a call with other types fails loudly instead of compiling
        if hasattr(kernel, "disable_compile"):  # (not with NUMBA_DISABLE_JIT=1: plain Python)
            kernel.disable_compile()
    _warmed = Warmed(time.perf_counter() - t0, filled)
    return _warmed


_warmed: Warmed | None = None  # how warm() went in this process


KERNELS = (null_basis, self_motion, decoupled_law)


if __name__ == "__main__":
    w = warm()
    print(f"law kernel {'filled the cache' if w.filled else 'loaded'} in {w.seconds:.2f} s ({_cache_dir()})")
