"""Shared helpers of tests/unit and tests/system, for tests that run the real `swarm` command
(`python -m launch.cli`) and real processes on loopback. pytest loads this file first, with
tests/ on sys.path, so test modules import these helpers with `from conftest import ...`."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def run_module(module: str, *args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    """Run `python -m MODULE ARGS...` to completion and capture its output."""
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
    )


def swarm(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    """Run `swarm ARGS...` to completion and capture its output."""
    return run_module("launch.cli", *args, timeout=timeout)


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead for our purposes
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def wait_dead(pids, timeout: float = 15.0) -> list[int]:
    """PIDs still alive after `timeout`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        left = [p for p in pids if alive(p)]
        if not left:
            return []
        time.sleep(0.05)
    return [p for p in pids if alive(p)]


def read_pids(out: Path, timeout: float = 60.0) -> dict[str, int]:
    deadline = time.monotonic() + timeout
    path = out / "pids.json"
    while time.monotonic() < deadline:
        if path.is_file():
            try:
                return json.loads(path.read_text())
            except json.JSONDecodeError:
                pass
        time.sleep(0.05)
    raise AssertionError(f"{path} was not written")


class Started:
    """Processes a test started; killed by PID (with their recorded children) at teardown."""

    def __init__(self):
        self.procs: list[subprocess.Popen] = []
        self.outs: list[Path] = []

    def swarm(self, *args: str, out: Path | None = None, env: dict | None = None) -> subprocess.Popen:
        """Start `swarm ARGS...` (with `env` added to the environment); its output lines collect
        in `proc.lines`."""
        p = subprocess.Popen(
            [sys.executable, "-m", "launch.cli", *args],
            cwd=ROOT,
            env=None if env is None else os.environ | env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            stdin=subprocess.DEVNULL,
        )
        p.lines = []
        threading.Thread(target=lambda: [p.lines.append(ln) for ln in p.stdout], daemon=True).start()
        self.procs.append(p)
        if out is not None:
            self.outs.append(out)
        return p

    def cleanup(self) -> None:
        pids = [p.pid for p in self.procs]
        for out in self.outs:
            if (out / "pids.json").is_file():
                pids += json.loads((out / "pids.json").read_text()).values()
        for pid in pids:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
        for p in self.procs:
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                pass


@pytest.fixture
def started():
    s = Started()
    yield s
    s.cleanup()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """A short recorded run (a folder with its record.mcap): two robots holding a plate
    through the hold scenario's push, in-process."""
    from launch.run.inprocess import run_inprocess
    from launch.scenarios.scenario import load_scenario
    from swarm import record_format as fmt

    out = tmp_path_factory.mktemp("run")
    run_inprocess(load_scenario("hold", robots=2, duration=1.0), 0, record=out / fmt.RECORD_FILE)
    return out


def free_port() -> int:
    from swarm.transport import free_port as fp

    return fp()


def wait_for(cond, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = cond()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def play(tmp_path: Path, scenario: str, *sets: str, robots: int | None = None, seed: int = 0) -> dict:
    """`swarm run SCENARIO` in one process: every variant through the same wire messages
    (launch.run.inprocess.play_inprocess), judged as `swarm run` judges it; its summary. With no
    processes and no transport, a scenario's checks cost a third of their run over processes."""
    from launch.run.inprocess import play_inprocess
    from launch.run.runner import run_scenario
    from launch.scenarios.scenario import load_scenario

    return run_scenario(
        load_scenario(scenario, robots, None, list(sets)), tmp_path / scenario, seed, play=play_inprocess
    )


def passed(summary: dict) -> dict:
    """The summary, once every check of it has passed (else the failed ones are the error)."""
    failed = [c for c in summary["checks"] if not c["passed"]]
    assert summary["passed"] and not failed, failed
    return summary


class Tee:
    """A record sink that hands every sample and event to each of the sinks it was given, by
    name (`Tee(new=writer, old=reference)`; each stays reachable as an attribute)."""

    def __init__(self, **sinks):
        self.sinks = list(sinks.values())
        self.__dict__.update(sinks)

    def sample(self, s) -> None:
        for sink in self.sinks:
            sink.sample(s)

    def event(self, e) -> None:
        for sink in self.sinks:
            sink.event(e)


INTERNALS = re.compile(r"\.rs:\d|Traceback|\b[A-Z]\w*(Error|Exception)\b|Errno|ZError")


def swarm_env(*args: str, env: dict[str, str | None] | None = None, cwd: Path = ROOT):
    """`swarm ARGS` with `env` changed (None: removed); its exit code and its lines."""
    e = dict(os.environ)
    for k, v in (env or {}).items():
        if v is None:
            e.pop(k, None)
        else:
            e[k] = v
    r = subprocess.run(
        [sys.executable, "-m", "launch.cli", *args],
        cwd=cwd,
        env=e,
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
    )
    return r.returncode, (r.stdout + r.stderr).strip().splitlines()


def says(result, code: int, line: str) -> None:
    """The command exited `code`, its last line is exactly `line` (a regex, full match), and
    nothing it printed shows an internal."""
    got, lines = result
    assert got == code, lines
    assert lines and re.fullmatch(line, lines[-1]), lines
    for ln in lines:
        assert not INTERNALS.search(ln), ln
