"""The `swarm` command line: the top layer, which may start or call every side.

Subcommands import their pieces lazily, so `swarm leader` starts fast. The process entry points
themselves are `python -m physics_server` and `python -m agents` (what the launcher starts);
`swarm server` and `swarm agent` run the same code in this process.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import signal
import sys
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from swarm.config import DEFAULT_ENDPOINT, DEFAULT_PORT, DEFAULT_RAMP_S, MAX_ROBOTS, LeaderLimits
from swarm.errors import LaunchError, UsageError, one_line_errors, setup_logging

if TYPE_CHECKING:
    from launch.run.worlds import Target

__all__ = ["Parser", "UsageError", "interruptible", "main", "parser"]

LIMITS = LeaderLimits()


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
    r.add_argument(
        "--no-acl",
        action="store_true",
        help="embedded peers instead of access control (the server's own router)",
    )
    r.add_argument(
        "--router",
        action="store_true",
        help="access control in a separate router process, between the server and everyone else",
    )
    r.add_argument(
        "--timeout",
        type=float,
        help="wall seconds before the run is stopped as a failure (default: 120 + 50 per sim second)",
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

    la = sub.add_parser("launch", help="start a server and N agents and keep them running")
    _scenario_args(la, "team")
    la.add_argument("--out", type=Path, help="run folder (default: runs/launch)")
    la.add_argument(
        "--port",
        type=int,
        help=f"port on 127.0.0.1 (default {DEFAULT_PORT}, or a free one if another world holds it)",
    )
    la.add_argument(
        "--no-acl",
        action="store_true",
        help="embedded peers instead of access control (the server's own router)",
    )
    la.add_argument(
        "--router",
        action="store_true",
        help="access control in a separate router process, between the server and everyone else",
    )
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
        "--max-duration",
        type=float,
        default=LIMITS.max_duration,
        help=f"s (default {LIMITS.max_duration:g})",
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
    bc.add_argument("--json", type=Path, help="also write {p50_us, p99_us, samples} here")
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
        "settings: lowlatency, no-express, default-runtime, fifo, ring (variant default zenoh-acl)",
    )
    bt.add_argument("--json", type=Path, help="also write the table here")
    bsc = bsub.add_parser("scale", help="a scenario at each team size over the real path: CSV and figure")
    bsc.add_argument("scenario", help="a scenario name from launch/scenarios/ or a .toml path")
    bsc.add_argument("--robots", default="1,2,4,8,16", help="team sizes (default 1,2,4,8,16)")
    bsc.add_argument("--duration", type=float, default=3.0, help="sim seconds per size (default 3)")
    bsc.add_argument("--out", type=Path, help="folder (default runs/scale-SCENARIO), a run per size in n<N>/")
    bsc.add_argument("--no-acl", action="store_true", help="embedded peers instead of access control")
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


def _existing(path: Path | None, what: str) -> None:
    if path is not None and not path.is_file():
        raise UsageError(f"{what} {path} not found")


def cmd_run(args: argparse.Namespace) -> int:
    from launch.experiments.checks import describe
    from launch.run import progress
    from launch.run.run_folder import RunFolder, clear_outputs
    from launch.run.runner import run_scenario
    from launch.run.text import counted, metric_lines, team_lines
    from launch.scenarios.scenario import load_scenario

    scn = load_scenario(args.scenario, args.robots, args.duration, args.sets)
    if args.timeout is not None and not (math.isfinite(args.timeout) and args.timeout > 0):
        raise UsageError(f"--timeout must be a positive number of seconds, got {args.timeout}")
    out = args.out or Path("runs") / scn.name
    with RunFolder(out):
        clear_outputs(out, scn.name, tuple(v.name for v in scn.variants))
        summary = run_scenario(
            scn,
            out,
            args.seed,
            acl=not args.no_acl,
            where=args.where,
            timeout=args.timeout,
            progress=progress.wanted(args.quiet),
        )
        if args.video and summary["record"]:
            from launch.viz.render import render

            for rec in summary["record"]:
                folder = Path(rec).parent
                if (folder / "record.mcap").is_file():
                    v = render(folder, folder / f"{scn.name}.mp4")
                    fps = f"{v.render_fps:.1f} fps"
                    print(f"  video {v.path}: {v.frames} frames in {v.seconds:.1f} s ({fps})")
    for c in summary["checks"]:
        mark = "INCOMPLETE" if c.get("incomplete") else "PASS" if c["passed"] else "FAIL"
        print(f"  {mark} {c['name']}: {describe(c['value'], c['limit'], c.get('bound', '≤'))}")
    for line in metric_lines(summary["metrics"]):
        print(line)
    for line in team_lines(summary.get("team", [])):
        print(line)
    for run, stops in summary["stopped_robots"].items():
        for s in stops:
            where = f"{run}: " if len(summary["stopped_robots"]) > 1 else ""
            print(f"  STOP {where}robot {s['robot']} at t={s['t']:.3f} s: {s['reason']}")
    for f in summary["failures"]:
        print(f"  FAILURE {f}")
    f = summary["failure"]
    if f is not None:
        when = f"after {f.get('wall_s', 0):.1f} s, at sim t={f.get('sim_t', 0):.3f} s"
        print(f"  FAILED {f['who']}: {f['what']} ({when})")
        print("  the checks above are on what was recorded, and incomplete")
    verdict = "passed" if summary["passed"] else "FAILED"
    print(
        f"swarm: {summary['scenario']} with {counted(summary['robots'], 'robot')} {verdict}; "
        f"summary in {out / 'summary.json'}"
    )
    return 0 if summary["passed"] else 1


def cmd_launch(args: argparse.Namespace) -> int:
    from launch.run.live import FOXGLOVE_PORT, launch_live
    from launch.run.run_folder import RunFolder, clear_outputs
    from launch.scenarios.scenario import load_scenario
    from swarm import transport

    # --foxglove, before anything starts: a port named must be free; without one, the default
    # if it is free, else a free one
    fox = args.foxglove
    fox_host = "127.0.0.1" if args.where is None else args.where.listen_host or args.where.host
    if fox is ...:
        fox = FOXGLOVE_PORT
        if fox == args.port or not transport.port_is_free(fox, fox_host):
            fox = transport.free_port(fox_host)
    elif fox is not None:
        if not 1 <= fox <= 65535:
            raise UsageError(f"--foxglove must be a port between 1 and 65535, got {fox}")
        if fox == args.port:
            raise UsageError(f"--foxglove {fox} is the world's --port too; give each its own")
        if not transport.port_is_free(fox, fox_host):
            raise UsageError(f"--foxglove: port {fox} is in use; name another, or give --foxglove alone")
    if args.view:
        from launch.viz.view import check_display

        check_display()
    scn = load_scenario(args.scenario, args.robots, None, args.sets).without_script()
    out = args.out or Path("runs") / "launch"

    def live(port: int) -> int:
        where, acl = args.where, not args.no_acl
        return launch_live(scn, out, args.seed, port, acl=acl, where=where, foxglove=fox, view=args.view)

    with RunFolder(out):
        clear_outputs(out, scn.name)
        if args.port is not None:
            return live(args.port)
        # the default port if no other world holds it, else a free one; two launches at once
        # may both see it free, and then the one that lost the race moves to a free port
        free = DEFAULT_PORT != fox and transport.port_is_free(DEFAULT_PORT)
        port = DEFAULT_PORT if free else transport.free_port()
        try:
            return live(port)
        except LaunchError as exc:
            if "Address already in use" not in str(exc):
                raise
        port = transport.free_port()
        logging.getLogger("swarm").warning(f"swarm: port {DEFAULT_PORT} was taken meanwhile; using {port}")
        clear_outputs(out, scn.name)
        return live(port)


def cmd_config(args: argparse.Namespace) -> int:
    from launch.scenarios.config_listing import lines
    from launch.scenarios.scenario import load_scenario

    scn = load_scenario(args.scenario, args.robots, None, args.sets)
    print(f"# {scn.name}: every key, as --set KEY=VALUE takes it; * where it differs from the default")
    for line in lines(scn):
        print(line)
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from launch.run.record import export_npz

    if args.npz is None:
        raise UsageError("say what to export, e.g. --npz")
    path = args.run_dir / "trajectory.npz" if args.npz is True else args.npz
    n = export_npz(args.run_dir, path)
    print(f"swarm: {n} samples of {args.run_dir} exported to {path}")
    return 0


def _target(args: argparse.Namespace, role: str) -> Target:
    """Where a client goes: (connect, zenoh config, world), as told or found (launch/run/worlds.py)."""
    from launch.run.worlds import find_target

    return find_target(args.connect, args.zenoh_config, args.world, role)


def _send(send: Any, msg: bytes, args: argparse.Namespace, what: str, role: str) -> int:
    """One message to the server through a client's `send`; one line says where it went."""
    _existing(args.zenoh_config, "zenoh config")
    connect, zenoh_config, world = _target(args, role)
    try:
        where = send(msg, world, connect, zenoh_config)
    except UsageError as exc:
        if zenoh_config is not None:
            raise
        raise UsageError(
            f"{exc}; if its access control is on (the default), add --zenoh-config DIR/zenoh/{role}.json5 "
            "(swarm launch prints it)"
        ) from None
    print(f"swarm: {what} sent to {where}")
    return 0


def cmd_leader(args: argparse.Namespace) -> int:
    from launch.clients.leader import push_message, release_message, send

    if args.action == "push":
        limits = LeaderLimits(
            max_force=args.max_force, max_torque=args.max_torque, max_duration=args.max_duration
        )
        msg = push_message(
            args.force, args.torque, args.at, args.frame, args.duration, args.ramp, limits, queued=args.queue
        )
    else:
        msg = release_message(args.ramp)
    return _send(send, msg, args, f"leader {args.action}", "leader")


def cmd_robot(args: argparse.Namespace) -> int:
    from launch.clients.operator import operator_message, send

    msg = operator_message(args.action, args.robot)
    return _send(send, msg, args, f"robot {args.robot} {args.action}", "operator")


def cmd_server(args: argparse.Namespace) -> int:
    from launch.scenarios.scenario import load_scenario
    from physics_server import server

    if args.config:
        cfg = server.read_config(args.config)
    else:
        cfg = load_scenario(args.scenario, args.robots, None, args.sets).config
    return server.run(cfg, args)


def cmd_agent(args: argparse.Namespace) -> int:
    from agents.process import main as agent_main

    return agent_main(args.agent_args, prog="swarm agent", errors="swarm")


def cmd_router(args: argparse.Namespace) -> int:
    from swarm.transport import run_router

    _existing(args.config, "router config")
    return run_router(args.config)


def _team_sizes(text: str) -> list[int]:
    try:
        sizes = [int(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"--robots takes comma-separated team sizes, e.g. 1,4,8,16; got {text!r}") from None
    if not sizes or any(not 1 <= n <= MAX_ROBOTS for n in sizes):
        raise UsageError(f"--robots: each team size must be between 1 and {MAX_ROBOTS}, got {text!r}")
    return sizes


def cmd_bench(args: argparse.Namespace) -> int:
    from launch.bench.controller import SCENARIOS, bench_controller
    from launch.scenarios.scenario import scenario_path

    if args.what == "spine":
        from launch.bench.spine import bench_spine

        sizes = _team_sizes(args.robots)
        scenario_path(args.scenario)
        if not (math.isfinite(args.duration) and 0 < args.duration <= 60):
            raise UsageError(f"--duration must be between 0 and 60 s, got {args.duration}")
        bench_spine(sizes, args.scenario, args.duration, args.json)
        return 0

    if args.what == "transport":
        from launch.bench.transport import bench_transport, parse_variants

        sizes = _team_sizes(args.robots)
        variants = parse_variants(args.variants, args.settings)
        if args.ticks < 1 or args.warmup < 0:
            raise UsageError(f"--ticks must be ≥ 1 and --warmup ≥ 0, got {args.ticks} and {args.warmup}")
        bench_transport(sizes, variants, args.ticks, args.warmup, args.json)
        return 0

    if args.what == "scale":
        from launch.bench.scale import bench_scale

        sizes = _team_sizes(args.robots)
        scenario_path(args.scenario)
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise UsageError(f"--duration must be positive, got {args.duration}")
        interruptible()  # Ctrl-C stops the run in progress cleanly, as for swarm run
        rows = bench_scale(
            args.scenario,
            sizes,
            args.duration,
            args.out,
            acl=not args.no_acl,
            json_path=args.json,
            seed=args.seed,
            sets=args.sets,
            where=args.where,
        )
        return 0 if rows and all(r.complete for r in rows) else 1

    names = args.scenario or list(SCENARIOS)
    for n in names:
        scenario_path(n)  # unknown names fail before any work
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError(f"--duration must be positive, got {args.duration}")
    if args.kernel_off_ticks < 0:
        raise UsageError(f"--kernel-off-ticks must be ≥ 0, got {args.kernel_off_ticks}")
    bench_controller(names, args.duration, args.json, off_ticks=args.kernel_off_ticks)
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    from launch.viz.render import main as render_main

    return render_main(args)


def cmd_view(args: argparse.Namespace) -> int:
    from launch.viz.view import main as view_main

    return view_main(args)


COMMANDS = {
    "bench": cmd_bench,
    "render": cmd_render,
    "view": cmd_view,
    "config": cmd_config,
    "export": cmd_export,
    "router": cmd_router,
    "run": cmd_run,
    "launch": cmd_launch,
    "leader": cmd_leader,
    "robot": cmd_robot,
    "server": cmd_server,
    "agent": cmd_agent,
}


def interruptible() -> None:
    """Ctrl-C and SIGTERM stop a run cleanly (children stopped in order, files written), even
    when the shell started us with SIGINT ignored, as it does for background jobs."""

    def stop(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)


def main(argv: list[str] | None = None, where: Any = None) -> int:
    """`where` (a launch.run.launcher.Placement) places a run's processes on other hosts
    (`python -m launch.hosts place`); by default everything is on loopback."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["agent"]:  # the agent's own parser reads its options (and its --help)
        return cmd_agent(argparse.Namespace(agent_args=argv[1:]))
    args = parser().parse_args(argv)
    args.where = where
    setup_logging(logging.INFO)
    if args.command in ("run", "launch"):
        interruptible()
    from swarm import transport

    if args.command == "router":
        transport.use_router_runtime()
    else:
        transport.use_endpoint_runtime()
    return one_line_errors("swarm", lambda: COMMANDS[args.command](_placed(_checked(args))))


def _checked(args: argparse.Namespace) -> argparse.Namespace:
    """The options every command shares, checked before any process starts: one line, exit 2."""
    duration = getattr(args, "duration", None)
    if args.command in ("run", "server") and duration is not None:
        if not (math.isfinite(duration) and duration > 0):
            raise UsageError(f"--duration must be a positive number of seconds, got {duration}")
    port = getattr(args, "port", None)
    if args.command == "launch" and port is not None and not 1 <= port <= 65535:
        raise UsageError(f"--port must be between 1 and 65535, got {port}")
    return args


def _placed(args: argparse.Namespace) -> argparse.Namespace:
    """`args` with `--router` folded into its placement (a separate router process)."""
    if getattr(args, "router", False):
        from launch.run.launcher import Placement

        if args.no_acl:
            raise UsageError("--router puts access control in a router process: it cannot go with --no-acl")
        args.where = dataclasses.replace(args.where or Placement(), router=True)
    return args


if __name__ == "__main__":
    sys.exit(main())
