"""Choosing and opening headless OpenGL for the renderer (launch/viz/render.py, docs/render.md).

The backend module (`mujoco.egl`, `mujoco.osmesa`) is imported directly, never through
`mujoco.GLContext`, which mujoco binds from MUJOCO_GL when `mujoco` is first imported (usually
long before a render starts, and to GLFW, which needs a display, when MUJOCO_GL is unset).
PyOpenGL fixes its platform for the process at its first import, so a failed EGL attempt would
leave OSMesa unusable in the same process: with MUJOCO_GL unset, each candidate is tried first
in a short-lived child interpreter (`probe_backend`), and only the first that works is loaded
here (`choose_backend`).
"""

from __future__ import annotations

import logging
import os
import re
import subprocess
import sys
import warnings
from collections.abc import Callable
from typing import Any

from swarm.errors import UsageError

BACKENDS = ("egl", "osmesa")  # tried in this order when MUJOCO_GL is unset
INSTALL_HINT = (
    "install libegl1 and libgl1-mesa-dri (Debian/Ubuntu) for EGL, or libosmesa6 for OSMesa "
    "(then MUJOCO_GL=osmesa)"
)


class NoHeadlessGL(UsageError):
    """No OpenGL context can be made without a display (exit 2: what to install is said)."""


_PROBE = """
import sys
if sys.argv[1] == "egl":
    from mujoco.egl import GLContext
else:
    from mujoco.osmesa import GLContext
import mujoco
c = GLContext(16, 16)
c.make_current()
mujoco.MjrContext(mujoco.MjModel.from_xml_string("<mujoco/>"), 100).free()
c.free()
"""


def probe_backend(backend: str, timeout: float = 60.0) -> str | None:
    """Try `backend` ("egl" or "osmesa") in a fresh interpreter with this one's environment
    (PYOPENGL_PLATFORM included: it constrains both alike): None if it made a GL context and a
    MuJoCo render context, else its error's last line."""
    env = dict(os.environ, MUJOCO_GL=backend)
    try:
        p = subprocess.run(
            [sys.executable, "-c", _PROBE, backend],
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout,
            stdin=subprocess.DEVNULL,
        )
    except subprocess.TimeoutExpired:
        return f"the probe took longer than {timeout:g} s"
    except OSError as exc:
        return f"the probe could not start ({exc.strerror or 'failed'})"
    if p.returncode == 0:
        return None
    return in_words(one_line(p.stderr or f"exit {p.returncode}"))


def in_words(line: str) -> str:
    """A child's last traceback line as a user reads it: without its exception's class, and a
    library that never loaded (PyOpenGL's half-made context) said so."""
    text = re.sub(r"^[\w.]*(Error|Exception|Warning): ", "", line)
    if "has no attribute" in text or not text:
        return "its library could not be loaded"
    return text


def one_line(text: str, limit: int = 120) -> str:
    """The last non-empty line of `text`, at most `limit` characters: cut after its first
    sentence when longer (a library's explanation follows it)."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    line = lines[-1] if lines else "failed"
    if len(line) > limit and ". " in line[:limit]:
        line = line[: line.index(". ") + 1]
    return line[:limit]


def _loaded_backend() -> str | None:
    """The backend whose module this process has imported already: PyOpenGL's platform is fixed
    for the process, so it is the only one that can work here."""
    for b in BACKENDS:
        if f"mujoco.{b}" in sys.modules:
            return b
    return None


def _mujoco_gl() -> str:
    """The backend MUJOCO_GL names ("" if unset); UsageError for one render cannot use."""
    env = os.environ.get("MUJOCO_GL", "").strip().lower()
    if env in ("glx", "glfw"):
        return "glfw"
    if env and env not in BACKENDS:
        raise UsageError(f"MUJOCO_GL={env}: render needs egl, osmesa or glfw (unset it to choose)")
    return env


def _quiet_pyopengl() -> None:
    """PyOpenGL logs a line for each library it fails to load and for a missing accelerator,
    and pyGLFW warns with its own errors (a traceback-like pair of lines each); the one-line
    error says what matters."""
    logging.getLogger("OpenGL").setLevel(logging.ERROR)
    warnings.filterwarnings("ignore", module="glfw")


def import_mujoco() -> Any:
    """`mujoco`, imported. mujoco loads MUJOCO_GL's backend at its import, and a backend whose
    library is missing fails it (with anything from ImportError to AttributeError): that is
    NoHeadlessGL here, one line naming what to install."""
    _quiet_pyopengl()
    try:
        import mujoco
    except Exception as exc:
        if not os.environ.get("MUJOCO_GL"):
            raise
        env = _mujoco_gl()
        why = one_line(str(exc) or "it failed")
        raise NoHeadlessGL(f"cannot import mujoco with MUJOCO_GL={env} ({why}): {INSTALL_HINT}") from None
    return mujoco


def choose_backend(probe: Callable[[str], str | None] = probe_backend) -> str:
    """The OpenGL backend to render with: the one loaded in this process already, else
    MUJOCO_GL when set (egl, osmesa, or glfw/glx for a desktop with a display), else the first
    of EGL and OSMesa that `probe` (in a child) finds working. Raises NoHeadlessGL, naming
    what to install, when none does."""
    loaded = _loaded_backend()
    if loaded:
        return loaded
    env = _mujoco_gl()
    if env:
        return env
    reasons = []
    for b in BACKENDS:
        why = probe(b)
        if why is None:
            os.environ.setdefault("MUJOCO_GL", b)  # children (and mujoco.Renderer users) agree
            return b
        reasons.append(f"{b}: {one_line(why)}")
    raise NoHeadlessGL(f"no headless OpenGL (tried {'; '.join(reasons)}): {INSTALL_HINT}")


def gl_context(backend: str, width: int, height: int) -> Any:
    """A current OpenGL context of `backend`, `width`×`height` px; NoHeadlessGL if it fails."""
    _quiet_pyopengl()
    if backend == "glfw" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise NoHeadlessGL(
            "MUJOCO_GL=glfw (or glx) needs a display, and DISPLAY is not set: unset MUJOCO_GL to render "
            "headless through EGL or OSMesa"
        )
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext  # type: ignore[no-redef]
        else:
            from mujoco.glfw import GLContext  # type: ignore[no-redef]
        ctx = GLContext(width, height)
        ctx.make_current()
    except Exception as exc:  # a missing library raises anything from ImportError to AttributeError
        why = one_line(str(exc) or "it failed")
        raise NoHeadlessGL(
            f"no headless OpenGL: MUJOCO_GL={backend} failed ({why}): {INSTALL_HINT}"
        ) from None
    return ctx
