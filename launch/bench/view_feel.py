"""`python -m launch.bench.view_feel`: what a drag in `swarm view` does at each team size, measured.

For each N it starts `swarm launch team --robots N` (in the mode asked) with a real viewer in a
private Xvfb, lets the viewer's synthetic drag pull the load 0.25 m along +x for 4 s of sim
time (the same code path as the mouse's), and reads the run's record and counters: how long,
in sim and in wall time, the load took to follow 5 and 15 cm, the peak force the spring asked,
the real-time factor, the server's overruns (real time) and the viewer's frame rate. It prints
one row per N (docs/view.md, "How a drag feels"). Every process it starts is stopped by PID.

    python -m launch.bench.view_feel [--robots 1,4,8] [--mode lockstep|realtime] [--out DIR]
                                     [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from launch.run.record import read_record
from swarm import record_format as fmt
from swarm import transport

DRAG = (0.25, 0.0, 0.0)  # m
DRAG_AT, DRAG_FOR = 3.0, 4.0  # s of sim time after the viewer's first state


def _wait(cond, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.1)
    return False


def one(n: int, mode: str, out: Path, display: str, extra: tuple[str, ...] = ()) -> dict:
    """One team size: a launch with a viewer that drags; returns its figures. `extra`: more
    `KEY=VALUE` settings for the launch (e.g. server.rt_priority=10)."""
    env = os.environ | {"DISPLAY": display}
    sets = ["--set", f"server.mode={mode}", *(a for kv in extra for a in ("--set", kv))]
    port = transport.free_port()
    cmd = [sys.executable, "-m", "launch.cli", "launch", "team", "--robots", str(n), "--port", str(port)]
    launch = subprocess.Popen(
        [*cmd, "--out", str(out), *sets], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT
    )
    viewer = None
    try:
        if not _wait(lambda: (out / "world.json").is_file() or launch.poll() is not None, 240):
            raise RuntimeError("the world did not start")
        if launch.poll() is not None:
            raise RuntimeError(f"the launch ended ({launch.returncode})")
        z = out / "zenoh"
        log = open(out / "dragger.log", "w")
        t0 = time.monotonic()
        viewer = subprocess.Popen(
            [sys.executable, "-m", "launch.cli", "view", "--zenoh-config", str(z / "monitor.json5"),
             "--leader-config", str(z / "leader.json5"), "--synthetic-drag", *map(str, DRAG),
             "--drag-at", str(DRAG_AT), "--drag-for", str(DRAG_FOR)],
            env=env, stdout=log, stderr=subprocess.STDOUT,
        )  # fmt: skip
        text = lambda: (out / "dragger.log").read_text()  # noqa: E731

        def ended() -> bool:
            return "synthetic drag ended" in text() or viewer.poll() is not None or launch.poll() is not None

        ok = _wait(ended, 600)
        time.sleep(2.0)
        wall = time.monotonic() - t0
    finally:
        if viewer is not None and viewer.poll() is None:
            viewer.send_signal(signal.SIGTERM)
            viewer.wait(30)
        if launch.poll() is None:
            launch.send_signal(signal.SIGINT)
            launch.wait(60)
    log_text = (out / "dragger.log").read_text()
    closed = [ln for ln in log_text.splitlines() if "closed after" in ln]  # the viewer's last line
    frames = int(closed[0].split("after ")[1].split(" frames")[0]) if closed else 0
    rec = read_record(out)
    lead = rec.messages.get(fmt.LEADER, [])
    tl = np.array([m["t"] for m in lead])
    f = np.array([m["wrench"][:3] for m in lead]).reshape(-1, 3)
    on = np.linalg.norm(f, axis=1) > 0.5
    loads = rec.messages[fmt.LOAD]
    t = np.array([m["t"] for m in loads])
    x = np.array([m["pose"][0] for m in loads])
    server = json.loads((out / "server.json").read_text())
    row: dict = {"robots": n, "mode": mode, "completed": bool(ok and on.any()), "rtf": server.get("rtf")}
    row |= {"overruns": server.get("overruns"), "viewer_fps": frames / wall if wall > 0 else 0.0}
    if on.any():
        t_on = tl[on][0]
        x0 = x[t <= t_on][-1]
        for cm in (5, 15):
            reached = t[(t > t_on) & (x - x0 >= cm / 100)]
            row[f"sim_s_to_{cm}cm"] = float(reached[0] - t_on) if len(reached) else None
            row[f"wall_s_to_{cm}cm"] = (
                float((reached[0] - t_on) / server["rtf"]) if len(reached) and server.get("rtf") else None
            )
        row["peak_force_n"] = float(np.linalg.norm(f[on], axis=1).max())
        row["moved_m"] = float(x[t <= tl[on][-1] + 0.5][-1] - x0)
    return row


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m launch.bench.view_feel")
    p.add_argument("--robots", default="1,4,8")
    p.add_argument("--mode", default="lockstep", choices=("lockstep", "realtime"))
    p.add_argument("--out", type=Path, default=Path("runs") / "view-feel")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="for the launch")
    a = p.parse_args(argv)
    if shutil.which("Xvfb") is None:
        print("view_feel: needs Xvfb (apt install xvfb)", file=sys.stderr)
        return 2
    fb = Path(tempfile.mkdtemp())
    k = next(k for k in range(90, 400) if not Path(f"/tmp/.X11-unix/X{k}").exists())
    xvfb = subprocess.Popen(
        ["Xvfb", f":{k}", "-screen", "0", "1280x800x24", "-fbdir", str(fb), "-nolisten", "tcp"]
    )
    try:
        _wait(lambda: Path(f"/tmp/.X11-unix/X{k}").exists(), 20)
        rows = []
        for n in [int(v) for v in a.robots.split(",")]:
            out = a.out / f"{a.mode}-n{n}"
            shutil.rmtree(out, ignore_errors=True)
            rows.append(one(n, a.mode, out, f":{k}", tuple(a.set)))
            print(json.dumps(rows[-1]), flush=True)
        (a.out / f"{a.mode}.json").write_text(json.dumps(rows, indent=2))
    finally:
        xvfb.terminate()
        xvfb.wait(10)
        shutil.rmtree(fb, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
