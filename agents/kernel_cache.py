"""Getting the agent's compiled kernels ready: compiled once per machine, loaded by every agent.

The kernels (agents/law_kernel.py and agents/wrench_kernel.py, and the small steps in
agents/filters.py, agents/context_switch.py, agents/base_drive.py and agents/share_estimator.py)
are cached on disk by numba (`cache=True`). `warm()` compiles (or loads) every one of them
under an exclusive file lock beside the cache, then leaves a marker; a process that finds the
marker loads without the lock. So N agents started at once on a cold cache compile once, not N
times at once (numba's cache is not safe against concurrent writers: numba/numba#4807, #10128).
Once ready, a kernel may not compile again: a call with other argument types fails loudly
instead of stalling a tick.

`is_ready()` needs neither numba nor the kernels: the launcher asks it before it spawns agents
and, on a machine's first run, compiles the cache in one process of its own first
(`python -m agents.kernel_cache`), so that the agents only load it.
"""

from __future__ import annotations

import fcntl
import hashlib
import importlib
import importlib.metadata
import os
import time
from pathlib import Path
from typing import NamedTuple

HERE = Path(__file__).resolve().parent
# the modules with compiled kernels: each has exercise() and KERNELS
MODULES = ("law_kernel", "filters", "wrench_kernel", "context_switch", "base_drive", "share_estimator")


def _jit_disabled() -> bool:
    """NUMBA_DISABLE_JIT=1: the kernels run as plain Python, nothing to compile or cache."""
    return os.environ.get("NUMBA_DISABLE_JIT", "0").strip() not in ("", "0")


def cache_key() -> str:
    """What a compiled cache depends on: the kernel modules' sources and time stamps (numba's
    own index checks them), numba's version, the CPU."""
    version = importlib.metadata.version("numba")
    h = hashlib.sha256(version.encode() + os.uname().machine.encode())
    for name in MODULES:
        path = HERE / f"{name}.py"
        h.update(path.read_bytes() + str(os.stat(path).st_mtime_ns).encode())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where the lock and the marker go: beside numba's cache (the kernels' __pycache__), or, if
    that cannot be written (an installed package), a folder of the user's."""
    if os.environ.get("NUMBA_CACHE_DIR"):  # numba caches there instead
        return Path(os.environ["NUMBA_CACHE_DIR"])
    folder = HERE / "__pycache__"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if os.access(folder, os.W_OK):
            return folder
    except OSError:
        pass
    return Path.home() / ".cache" / "force-swarm"


def marker() -> Path:
    """The file that says this cache is compiled."""
    return cache_dir() / f"kernels.{cache_key()}.ready"


def is_ready() -> bool:
    """Whether an agent starting now only loads its kernels (no compile). Cheap: no numba."""
    return _jit_disabled() or marker().exists()


def _exercise() -> None:
    for name in MODULES:
        importlib.import_module(f"agents.{name}").exercise()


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
    first call went.

    Raises:
        TimeoutError: another process held the lock for `timeout_s` seconds.
    """
    global _warmed
    if _warmed is not None:
        return _warmed
    t0 = time.perf_counter()
    filled = False
    folder = cache_dir()
    ready = marker()
    if not ready.exists() and not _jit_disabled():
        folder.mkdir(parents=True, exist_ok=True)
        with open(folder / "kernels.lock", "a") as lock:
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
                if not ready.exists():  # nobody compiled it while this process waited
                    _exercise()
                    ready.touch()
                    filled = True
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)
    _exercise()  # loads (a no-op when it just compiled)
    for name in MODULES:  # from now on a call with other types fails loudly instead of compiling
        for kernel in importlib.import_module(f"agents.{name}").KERNELS:
            if hasattr(kernel, "disable_compile"):  # (not with NUMBA_DISABLE_JIT=1: plain Python)
                kernel.disable_compile()
    _warmed = Warmed(time.perf_counter() - t0, filled)
    return _warmed


_warmed: Warmed | None = None  # how warm() went in this process


if __name__ == "__main__":
    w = warm()
    how = "filled the cache" if w.filled else "loaded"
    print(f"agent kernels {how} in {w.seconds:.2f} s ({cache_dir()})")
