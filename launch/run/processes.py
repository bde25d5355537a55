"""Child processes of a launch: started with a pipe to their log, stopped by PID, never by name."""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:  # runs in the child between fork and exec (Linux)
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def exit_words(code: int | None) -> str:
    """A process's exit code in words: a negative one is the signal that ended it."""
    if code is None:
        return "is still running"
    if code >= 0:
        return f"exited with code {code}"
    try:
        name = signal.Signals(-code).name
    except ValueError:
        name = "an unknown signal"
    verb = "was killed" if -code == signal.SIGKILL else "was stopped"
    return f"{verb} (signal {-code}, {name})"


class Child:
    """One `python -m MODULE ...` process; its output goes to `log` and is watched for lines.
    `prefix` goes before the interpreter, e.g. `ip netns exec NS` to start it on another
    (namespace) host; it must exec the command in place, so that `pid` is the Python process."""

    def __init__(
        self,
        name: str,
        args: list[str],
        log: Path,
        env: dict | None = None,
        prefix: Sequence[str] = (),
        module: str = "launch.cli",
    ):
        self.name = name
        log.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(log, "w", buffering=1)
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self.proc = subprocess.Popen(
            [*prefix, sys.executable, "-m", module, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            bufsize=1,
            env=env,
            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
            start_new_session=True,
        )  # Ctrl-C reaches the launcher only; it stops us in order
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._log.write(line)
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def wait_line(self, needle: str, timeout: float) -> bool:
        """True once a line containing `needle` was printed; False on timeout or exit."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                if any(needle in ln for ln in self.lines):
                    return True
                left = deadline - time.monotonic()
                if left <= 0 or (self.proc.poll() is not None and not self._reader.is_alive()):
                    return False
                self._cond.wait(min(left, 0.1))

    def alive(self) -> bool:
        return self.proc.poll() is None

    def cpu_s(self) -> float | None:
        """The process's CPU time so far (s, user + sys of every thread, in the kernel's clock
        ticks: 10 ms on most Linux systems), from /proc; None where it cannot be read."""
        try:
            stat = Path(f"/proc/{self.proc.pid}/stat").read_text()
        except OSError:
            return None
        fields = stat.rsplit(")", 1)[1].split()  # after "pid (comm)": state is fields[0]
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime

    def last_lines(self, k: int = 3) -> str:
        with self._cond:
            return " | ".join(self.lines[-k:])

    def reason(self) -> str:
        """Why it ended, in its own words: its last error line (without the "PROG: error: "
        before it), else "its last line: …", else "it printed nothing"."""
        with self._cond:
            errors = [ln for ln in self.lines if ": error: " in ln]
            if errors:
                return errors[-1].split(": error: ", 1)[1]
            return f"its last line: {self.lines[-1]}" if self.lines else "it printed nothing"

    def ended(self) -> str:
        """How it ended, in words: "exited with code 1", "was killed (signal 9, SIGKILL)"."""
        return exit_words(self.proc.returncode)

    def stop(self, timeout: float = 5.0) -> int | None:
        """SIGTERM, then SIGKILL after `timeout`; returns the exit code."""
        if self.proc.poll() is None:
            try:
                os.kill(self.proc.pid, signal.SIGTERM)
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
            except ProcessLookupError:
                pass
        self._reader.join(timeout=2)
        self._log.close()
        return self.proc.returncode
