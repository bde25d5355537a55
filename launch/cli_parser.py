"""The `swarm` command's options (launch/cli.py runs the commands): a subparser per command, with
its defaults and help; a bad option is one line, exit 2."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from launch.clients.options import wait_arg
from swarm.config import (
    DEFAULT_ENDPOINT,
    DEFAULT_PORT,
    DEFAULT_RAMP_S,
    MAX_ROBOTS,
    LeaderLimits,
)

LIMITS = LeaderLimits()
MAX_LINK_DELAY_MS = 100.0  # one way: past it a tick's round trip nears the server's re-offer (0.5 s)


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # type: ignore[no-untyped-def]  # one line, exit 2, no usage dump
        print(f"swarm: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("force-swarm")
    except PackageNotFoundError:  # run from a checkout that was never installed
        return "unknown (not installed)"


def _scenario_list() -> str:
    """The scenarios, one line each, for `swarm run --help`."""
    from launch.scenarios.scenario import scenario_summaries

    rows = scenario_summaries()
    width = max(len(n) for n in rows)
    return "scenarios:\n" + "\n".join(f"  {n:<{width}}  {s}" for n, s in rows.items())


def _scenario_args(p: argparse.ArgumentParser, default_scenario: str | None = None) -> None:
    if default_scenario is None:
        p.add_argument("scenario", help="a scenario name from launch/scenarios/ or a .toml path")
    else:
        p.add_argument("scenario", nargs="?", default=default_scenario)
    p.add_argument("--robots", type=int, help=f"number of robots (1 to {MAX_ROBOTS})")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a dotted key of the scenario, e.g. load.mass=8",
    )


def link_delay(text: str) -> tuple[float, float]:
    """`--link-delay`: "D", "D±J" or "D+-J" (ms, one way) → (D, J) ms; ArgumentTypeError (one line)
    unless 0 ≤ J ≤ D ≤ MAX_LINK_DELAY_MS."""
    delay, sep, jitter = text.replace("+-", "±").partition("±")
    try:
        d, j = float(delay), float(jitter) if sep else 0.0
    except ValueError:
        raise argparse.ArgumentTypeError(f"is D or D±J in ms (e.g. 1 or 1±0.5), got {text!r}") from None
    if not 0 <= j <= d <= MAX_LINK_DELAY_MS:  # NaN fails too
        raise argparse.ArgumentTypeError(f"needs 0 ≤ J ≤ D ≤ {MAX_LINK_DELAY_MS:g} ms, got {text!r}")
    return d, j


def _access_args(p: argparse.ArgumentParser) -> None:
    """How a run's access control is set up (`swarm run`, `swarm launch`)."""
    p.add_argument(
        "--no-acl",
        action="store_true",
        help="embedded peers instead of access control (the server's own router)",
    )
    p.add_argument(
        "--router",
        action="store_true",
        help="access control in a separate router process, between the server and everyone else",
    )


def parser() -> argparse.ArgumentParser:
    p = Parser(prog="swarm", description="force-swarm: cooperative manipulation without communication")
    p.add_argument("--version", action="version", version=f"force-swarm {_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)

    r = sub.add_parser(
        "run",
        help="run a scenario to completion and write DIR/summary.json",
        epilog=_scenario_list(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _scenario_args(r)
    r.add_argument("--duration", type=float, help="sim seconds (default: the scenario's)")
    r.add_argument("--out", type=Path, help="run folder (default: runs/SCENARIO)")
    _access_args(r)
    r.add_argument(
        "--timeout",
        type=float,
        help="wall seconds before the run is stopped as a failure (default: 120 + 50 per sim second)",
    )
    r.add_argument(
        "--link-delay",
        type=link_delay,
        metavar="D[±J]",
        help="the agents reach the server through a relay process that holds each chunk D ± J ms "
        "(uniform, order kept), one way, e.g. 1, 1±0.5 or 1+-0.5; on loopback only (docs/relay.md)",
    )
    r.add_argument("--video", action="store_true", help="render DIR/SCENARIO.mp4 from the record at the end")
    r.add_argument("--quiet", action="store_true", help="no live progress line")

    cf = sub.add_parser(
        "config", help="a scenario's resolved configuration: every --set key, its value and default"
    )
    _scenario_args(cf)

    ex = sub.add_parser("export", help="derived exports of a run's record")
    ex.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run folder holding record.mcap")
    ex.add_argument(
        "--npz",
        type=Path,
        nargs="?",
        const=True,
        help="the ground truth as .npz (default RUN_DIR/trajectory.npz)",
    )

    rc = sub.add_parser("record", help="a run's record: recover one cut short by a kill")
    rsub = rc.add_subparsers(dest="action", required=True, metavar="ACTION")
    rr = rsub.add_parser(
        "recover",
        help="rewrite a cut-short record.mcap into a complete, indexed one (the original kept "
        "as record.cut.mcap)",
    )
    rr.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run folder holding record.mcap")

    la = sub.add_parser("launch", help="start a server and N agents and keep them running")
    _scenario_args(la, "team")
    la.add_argument("--out", type=Path, help="run folder (default: runs/launch)")
    la.add_argument(
        "--port",
        type=int,
        help=f"port on 127.0.0.1 (default {DEFAULT_PORT}, or a free one if another world holds it)",
    )
    _access_args(la)
    la.add_argument(
        "--view",
        action="store_true",
        help="open a live window on the world (swarm view) once it runs; the mouse is the leader",
    )
    la.add_argument(
        "--foxglove",
        nargs="?",
        const=...,  # no port named (argparse would run a str const through int): see cmd_launch
        type=int,
        metavar="PORT",
        help="serve the run's record live to Foxglove on ws://127.0.0.1:PORT (default 8765, or a free "
        "port if that one is taken); put it after the scenario",
    )

    ld = sub.add_parser("leader", help="push on (or release) the load of a running world")
    lsub = ld.add_subparsers(dest="action", required=True, parser_class=Parser)
    push = lsub.add_parser("push")
    push.add_argument("--force", type=float, nargs=3, required=True, metavar=("FX", "FY", "FZ"))
    push.add_argument("--torque", type=float, nargs=3, default=[0, 0, 0], metavar=("TX", "TY", "TZ"))
    push.add_argument(
        "--at",
        type=float,
        nargs=3,
        default=[0, 0, 0],
        metavar=("X", "Y", "Z"),
        help="application point on the load, load frame (m)",
    )
    push.add_argument("--frame", choices=("world", "load"), default="world")
    push.add_argument("--duration", type=float, default=math.inf, help="s (default: until release)")
    push.add_argument("--ramp", type=float, default=DEFAULT_RAMP_S, help=f"s (default: {DEFAULT_RAMP_S:g})")
    push.add_argument(
        "--queue",
        action="store_true",
        help="begin when the pushes already scheduled have ended (default: replace the current push now)",
    )
    rel = lsub.add_parser("release")
    rel.add_argument("--ramp", type=float, default=DEFAULT_RAMP_S)
    for q in (push, rel):
        wait_arg(q)
        q.add_argument("--connect", default=None, help=f"server endpoint (default {DEFAULT_ENDPOINT})")
        q.add_argument(
            "--zenoh-config",
            type=Path,
            help="the leader's client config of an access-controlled run (DIR/zenoh/leader.json5)",
        )
        q.add_argument("--world", default="default")
    # the client's own bounds on a push (the server checks again against its own)
    push.add_argument(
        "--max-force", type=float, default=LIMITS.max_force, help=f"N (default {LIMITS.max_force:g})"
    )
    push.add_argument(
        "--max-torque", type=float, default=LIMITS.max_torque, help=f"N·m (default {LIMITS.max_torque:g})"
    )
    push.add_argument(
        "--max-duration", type=float, default=LIMITS.max_duration, help=f"s (default {LIMITS.max_duration:g})"
    )

    rb = sub.add_parser("robot", help="an operator's command to a running world's server")
    rbsub = rb.add_subparsers(dest="action", required=True, parser_class=Parser)
    for action, what in (
        ("reset", "reset robot I's safe stop"),
        ("release", "open robot I's grasp: it lets go of the load and leaves the team"),
        ("grasp", "close robot I's grasp again (it joins the team), if its hand is at its grasp"),
    ):
        op = rbsub.add_parser(action, help=what)
        op.add_argument("robot", type=int, metavar="I", help=f"the robot's id (0 to {MAX_ROBOTS - 1})")
        op.add_argument("--world", default="default")
        wait_arg(op)
        op.add_argument("--connect", default=None, help=f"server endpoint (default {DEFAULT_ENDPOINT})")
        op.add_argument(
            "--zenoh-config",
            type=Path,
            help="the operator's client config of an access-controlled run (DIR/zenoh/operator.json5)",
        )

    s = sub.add_parser("server", help="run the physics server alone")
    _scenario_args(s, "hold")
    s.add_argument("--config", type=Path, help="a resolved config.json (instead of a scenario)")
    s.add_argument("--listen", default=None, help=f"endpoint (default {DEFAULT_ENDPOINT})")
    s.add_argument("--out", type=Path)
    s.add_argument("--duration", type=float, help="sim seconds (default: run until stopped)")
    s.add_argument("--expect-script", type=int, default=0, help=argparse.SUPPRESS)
    s.add_argument("--zenoh-config", type=Path, help="a complete Zenoh config (e.g. a router client)")

    ro = sub.add_parser("router", help="run a Zenoh router (access control, auth) in this process")
    ro.add_argument("--config", type=Path, required=True, help="DIR/zenoh/router.json5")

    b = sub.add_parser("bench", help="time the control step, the server's tick, the transport, the scaling")
    bsub = b.add_subparsers(dest="what", required=True, parser_class=Parser)
    bc = bsub.add_parser("controller", help="the full control step, in-process, p50 and p99")
    bc.add_argument(
        "--json", type=Path, help="also write the step, its floors and ratios and the machine here"
    )
    bc.add_argument("--scenario", action="append", help="scenario(s) to replay (default fig2, fig4, fig5)")
    bc.add_argument("--duration", type=float, help="sim seconds per scenario (default: the scenario's)")
    bc.add_argument(
        "--kernel-off-ticks",
        type=int,
        default=1000,
        help="also time this many first ticks with the compiled kernels off (default 1000; 0: skip)",
    )
    bs = bsub.add_parser("spine", help="the server's CPU per tick, phase by phase, against raw mj_step")
    bs.add_argument("--robots", default="1,4,8,16", help="team sizes, comma-separated (default 1,4,8,16)")
    bs.add_argument("--scenario", default="carry", help="the scenario run at each size (default carry)")
    bs.add_argument("--duration", type=float, default=1.0, help="sim seconds per size (default 1)")
    bs.add_argument("--json", type=Path, help="also write the table here")
    bt = bsub.add_parser("transport", help="the messaging floor: a hub, N echo processes, no physics")
    bt.add_argument("--robots", default="1,4,8,16", help="echo counts, comma-separated (default 1,4,8,16)")
    bt.add_argument("--ticks", type=int, default=2000, help="timed rounds per row (default 2000)")
    bt.add_argument("--warmup", type=int, default=200, help="untimed rounds first (default 200)")
    bt.add_argument(
        "--variants",
        default="udp,zenoh-peer,zenoh-router,zenoh-acl,project",
        help="paths to measure, comma-separated (default: all five)",
    )
    bt.add_argument(
        "--settings",
        default="",
        help="extra rows, comma-separated [VARIANT:]SETTING[+SETTING], e.g. lowlatency,zenoh-peer:fifo; "
        "settings: lowlatency, no-express, default-runtime, fifo, ring, unixsock (variant default zenoh-acl)",
    )
    bt.add_argument("--json", type=Path, help="also write the table here")
    bsc = bsub.add_parser("scale", help="a scenario at each team size over the real path: CSV and figure")
    bsc.add_argument("scenario", help="a scenario name from launch/scenarios/ or a .toml path")
    bsc.add_argument("--robots", default="1,2,4,8,16", help="team sizes (default 1,2,4,8,16)")
    bsc.add_argument("--duration", type=float, default=3.0, help="sim seconds per size (default 3)")
    bsc.add_argument("--out", type=Path, help="folder (default runs/scale-SCENARIO), a run per size in n<N>/")
    _access_args(bsc)  # --router: the router's CPU joins the CPU columns
    bsc.add_argument("--seed", type=int, default=0)
    bsc.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    bsc.add_argument("--json", type=Path, help="also write the table here")

    from launch.viz import render

    render.add_arguments(sub.add_parser("render", help="an MP4 of a run, replayed from its record"))
    from launch.viz import view

    view.add_arguments(
        sub.add_parser("view", help="a live window on a running world; the mouse is the leader")
    )

    a = sub.add_parser(
        "agent", help="run one robot's agent (swarm agent --help for its options)", add_help=False
    )
    a.add_argument("agent_args", nargs=argparse.REMAINDER)
    return p
