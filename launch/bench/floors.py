"""The agent step's floor: work every step does that no rewrite of the agent would remove, timed
call by call in the same process as the step (`swarm bench controller`, launch/bench/controller.py).

- `computeAllTerms`: Pinocchio's pass on the agent's own arm model (a fresh `RobotModel` of the
  same arm and share), at the configurations the step sees (q, q̇ of each recorded message).
- `dispatch`: a trivial numba-compiled function of three small arrays. This is numba's cost per
  call from Python (type the arguments, pick the compiled overload, unbox each array, call, box
  the result). Each of the step's kernel calls pays it, plus a little more for each extra
  argument.
- `solve`: `numpy.linalg.solve` of a fixed 7×7 system (one numpy call with its LAPACK work).

Each call is timed on its own with `time.perf_counter_ns`, so each time includes about one read
of the clock (0.1 µs on the development VM): next to nothing for the step, a fifth of `dispatch`.

A block of each floor runs after each block of steps (`controller.interleaved_times`), so a
drift of the machine (another process, the clock) reaches the step and its floor alike, and the
ratio step / floor compares across machines and sessions better than microseconds do.
`machine` says what the step's speed depends on besides the code: the interpreter's build, the
CPU and the vector units numba compiles for, the kernel's speculation mitigations.
"""

from __future__ import annotations

import os
import platform
import sys
import sysconfig
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numba import njit

from agents.model import RobotModel

FLOORS = ("computeAllTerms", "dispatch", "solve")  # in the order they run after a step block
# the step's ratio is to this one: the step's own largest piece of fixed work (M, C q̇ + g and the
# Jacobians of eq. 1), all in compiled C++, so it moves with the CPU and its caches, not Python
MAIN_FLOOR = "computeAllTerms"


@njit(nogil=True)
def _touch(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover (compiled)
    """The dispatch floor's kernel: next to no work (one add)."""
    out[0] = a[0] + b[0]


class Floors:
    """The floors of one agent's step, on its own arm model and its recorded configurations."""

    def __init__(
        self, arm: str, share_mass: float, share_com: Sequence[float] | np.ndarray, states: np.ndarray
    ):
        """Args:
        arm: the agent's arm model (swarm/arms.py).
        share_mass: kg, its believed share at the start (eq. 1: it changes M, C q̇ + g).
        share_com: (3,) m, the share's CoM in the TCP frame.
        states: (n, 2, nv) q (rad) and q̇ (rad/s) of each step, in the step's order.
        """
        self.model = RobotModel(share_mass, share_com, arm=arm)
        self.states = np.ascontiguousarray(states, dtype=float)
        rng = np.random.default_rng(0)
        a = rng.normal(size=(7, 7))
        self.A, self.b = a.dot(a.T) + 7 * np.eye(7), rng.normal(size=7)  # fixed, well conditioned
        self.x, self.y, self.out = np.ones(6), np.ones(6), np.zeros(6)
        _touch(self.x, self.y, self.out)  # compiled now, not in the first timed block
        self.runs: dict[str, Callable[[int, int, np.ndarray], None]] = {
            "computeAllTerms": self.compute_all_terms,
            "dispatch": self.dispatch,
            "solve": self.solve,
        }

    def compute_all_terms(self, k0: int, k1: int, out: np.ndarray) -> None:
        """Time `computeAllTerms` at states k0..k1−1 into out[k0:k1] (µs each)."""
        m, d, states, clock = self.model.model, self.model.data, self.states, time.perf_counter_ns
        f = pin.computeAllTerms
        for k in range(k0, k1):
            q, dq = states[k]
            t0 = clock()
            f(m, d, q, dq)
            out[k] = (clock() - t0) / 1e3

    def dispatch(self, k0: int, k1: int, out: np.ndarray) -> None:
        """Time k1 − k0 calls of the trivial compiled kernel into out[k0:k1] (µs each)."""
        x, y, o, clock = self.x, self.y, self.out, time.perf_counter_ns
        for k in range(k0, k1):
            t0 = clock()
            _touch(x, y, o)
            out[k] = (clock() - t0) / 1e3

    def solve(self, k0: int, k1: int, out: np.ndarray) -> None:
        """Time k1 − k0 solves of the fixed 7×7 system into out[k0:k1] (µs each)."""
        A, b, clock, f = self.A, self.b, time.perf_counter_ns, np.linalg.solve
        for k in range(k0, k1):
            t0 = clock()
            f(A, b)
            out[k] = (clock() - t0) / 1e3


def percentiles(t: np.ndarray) -> dict[str, float]:
    """p50 and p99 of per-call times (µs)."""
    return {"p50_us": float(np.percentile(t, 50)), "p99_us": float(np.percentile(t, 99))}


def summarize(times: dict[str, np.ndarray]) -> dict[str, Any]:
    """The step against its floor, from per-call times (µs) under "step" and each of FLOORS (of
    one run, interleaved): their p50 and p99, the floor's sum (of the p50s, and of the p99s), and
    the ratios of the step to MAIN_FLOOR and to that sum (p50 to p50, p99 to p99)."""
    step = percentiles(times["step"])
    floor = {name: percentiles(times[name]) for name in FLOORS}
    total = {q: sum(floor[name][q] for name in FLOORS) for q in ("p50_us", "p99_us")}
    main = floor[MAIN_FLOOR]
    return {
        "step": step,
        "floor": floor,
        "floor_sum": total,
        "main_floor": MAIN_FLOOR,
        "ratio": {q[:3]: step[q] / main[q] for q in ("p50_us", "p99_us")},  # step / MAIN_FLOOR
        "ratio_floor_sum": {q[:3]: step[q] / total[q] for q in ("p50_us", "p99_us")},
    }


def describe(s: dict[str, Any]) -> list[str]:
    """`summarize`'s figures as printed lines: the floors, then the step and its ratios."""
    f, r, t = s["floor"], s["ratio"], s["ratio_floor_sum"]
    parts = ", ".join(f"{n} {f[n]['p50_us']:.2f} / {f[n]['p99_us']:.2f}" for n in FLOORS)
    total = s["floor_sum"]
    return [
        f"floors, p50 / p99 µs: {parts} (sum {total['p50_us']:.2f} / {total['p99_us']:.2f})",
        f"step {s['step']['p50_us']:.1f} / {s['step']['p99_us']:.1f} µs: "
        f"step / {s['main_floor']} (the main floor) ×{r['p50']:.2f} at p50 (×{r['p99']:.2f} at p99); "
        f"step / sum of floors ×{t['p50']:.2f} (×{t['p99']:.2f})",
    ]


VECTOR_UNITS = ("sse4.2", "avx", "avx2", "fma", "avx512f")  # the ones numba's code may use


def _cpu_model() -> str:
    """The CPU's model name (Linux's /proc/cpuinfo), else the machine type."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.machine()


def _mitigations(folder: Path = Path("/sys/devices/system/cpu/vulnerabilities")) -> str:
    """The kernel's speculation mitigations in a few words: the mitigated and the vulnerable
    (spectre_v2 with its method: retpolines or eIBRS change what an indirect call costs), and
    how many are not affected; "" where the folder is unreadable (not Linux)."""
    try:
        states = {p.name: p.read_text().strip() for p in sorted(folder.iterdir())}
    except OSError:
        return ""
    mitigated, vulnerable = [], []
    for name, state in states.items():
        if state.startswith("Mitigation"):
            how = state.split(":", 1)[1].split(";")[0].strip() if name == "spectre_v2" else ""
            mitigated.append(f"{name} ({how})" if how else name)
        elif state.startswith("Vulnerable"):
            vulnerable.append(name)
    clear = sum(1 for s in states.values() if s == "Not affected")
    return (
        f"mitigated: {', '.join(mitigated) or 'none'}; vulnerable: {', '.join(vulnerable) or 'none'}; "
        f"{clear} not affected"
    )


def _process_speculation() -> str:
    """This process's own speculation controls (Linux's /proc/self/status), "" elsewhere."""
    try:
        with open("/proc/self/status") as f:
            found = [ln.split(":", 1) for ln in f if ln.startswith("Specul")]
    except OSError:
        return ""
    return ", ".join(f"{k.strip()} {v.strip()}" for k, v in found)


def machine() -> dict[str, str]:
    """What the step's speed depends on besides the code: the interpreter and its build (a
    shared libpython, the configure flags for PGO and LTO), numpy and numba, the CPU numba
    compiles for (its name, `numba.config.CPU_NAME` where set, and which vector units its
    features enable), the CPU's model, and the kernel's speculation mitigations (Linux)."""
    import numba
    from numba.core.registry import cpu_target

    cfg = sysconfig.get_config_var("CONFIG_ARGS") or ""
    build = [
        "shared libpython" if sysconfig.get_config_var("Py_ENABLE_SHARED") else "static libpython",
        "--enable-optimizations" if "--enable-optimizations" in cfg else "no --enable-optimizations",
        "--with-lto" if "--with-lto" in cfg else "no --with-lto",
    ]
    _, cpu, features = cpu_target.target_context.codegen().magic_tuple()
    enabled = set(f[1:] for f in features.split(",") if f.startswith("+"))
    units = " ".join(u for u in VECTOR_UNITS if u in enabled)
    config: Any = numba.config  # its settings are set at import, unknown to mypy
    chosen = config.CPU_NAME or os.environ.get("NUMBA_CPU_NAME")
    return {
        "python": f"{platform.python_implementation()} {platform.python_version()} ({', '.join(build)})",
        "executable": sys.executable,
        "numpy": np.__version__,
        "numba": numba.__version__,
        "numba_cpu": f"{cpu} ({'NUMBA_CPU_NAME=' + chosen if chosen else 'the host'})",
        "numba_vector_units": units or "none",
        "numba_cpu_features": str(config.CPU_FEATURES or "the host's"),
        "cpu": _cpu_model(),
        "cores": str(os.cpu_count()),
        "mitigations": _mitigations(),
        "process_speculation": _process_speculation(),
    }


def machine_line(m: dict[str, str]) -> str:
    """`machine()` in one printed line."""
    line = (
        f"machine: {m['python']}, numpy {m['numpy']}, numba {m['numba']} compiling for "
        f"{m['numba_cpu']} with {m['numba_vector_units']}, {m['cpu']} ({m['cores']} cores)"
    )
    line += f"; {m['mitigations']}" if m["mitigations"] else ""
    return line + (f"; this process: {m['process_speculation']}" if m["process_speculation"] else "")
