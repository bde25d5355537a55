"""The `swarm` command line: the top layer, which may start or call every side.

Subcommands import their pieces lazily, so `swarm leader` starts fast. The process entry points
themselves are `python -m physics_server` and `python -m agents` (what the launcher starts);
`swarm server` and `swarm agent` run the same code in this process. The options are
launch/cli_parser.py's.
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

from swarm.config import DEFAULT_PORT, MAX_ROBOTS, LeaderLimits
from swarm.errors import LaunchError, UsageError, one_line_errors, setup_logging

if TYPE_CHECKING:
    from launch.run.worlds import Target

__all__ = ["UsageError", "interruptible", "main"]


def _existing(path: Path | None, what: str) -> None:
    if path is not None and not path.is_file():
        raise UsageError(f"{what} {path} not found")


def cmd_run(args: argparse.Namespace) -> int:
    from launch.experiments.checks import describe
    from launch.run import progress
    from launch.run.run_folder import RunFolder, clear_outputs
    from launch.run.runner import run_scenario
    from launch.run.text import counted, link_lines, metric_lines, team_lines
    from launch.scenarios.scenario import load_scenario

    scn = load_scenario(args.scenario, args.robots, args.duration, args.sets)
    if args.timeout is not None and not (math.isfinite(args.timeout) and args.timeout > 0):
        raise UsageError(f"--timeout must be a positive number of seconds, got {args.timeout}")
    out = args.out or Path("runs") / scn.name
    with RunFolder(out):
        clear_outputs(out, scn.name, tuple(v.name for v in scn.variants))
        live = progress.wanted(args.quiet)
        summary = run_scenario(
            scn, out, args.seed, acl=not args.no_acl, where=args.where, timeout=args.timeout, progress=live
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
    for line in link_lines(summary.get("link")):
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
    where = (
        f"summary in {out / 'summary.json'}"
        if summary.get("summary_written", True)
        else "the summary could not be written: the lines above are its essentials"
    )
    print(f"swarm: {summary['scenario']} with {counted(summary['robots'], 'robot')} {verdict}; {where}")
    return 0 if summary["passed"] else 1


def cmd_launch(args: argparse.Namespace) -> int:
    from launch.run.live import FOXGLOVE_PORT, launch_live
    from launch.run.run_folder import RunFolder, clear_outputs
    from launch.scenarios.scenario import load_scenario
    from swarm import transport

    # --foxglove, before anything starts: a port named must be free; without one, the default
    # if it is free, else a free one
    fox = args.foxglove
    host = "127.0.0.1" if args.where is None else args.where.listen_host or args.where.host
    if fox is ...:
        fox = FOXGLOVE_PORT
        if fox == args.port or not transport.port_is_free(fox, host):
            fox = transport.free_port(host)
    elif fox is not None:
        if not 1 <= fox <= 65535:
            raise UsageError(f"--foxglove must be a port between 1 and 65535, got {fox}")
        if fox == args.port:
            raise UsageError(f"--foxglove {fox} is the world's --port too; give each its own")
        if not transport.port_is_free(fox, host):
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
            if not transport.port_is_free(args.port, host):
                raise UsageError(
                    f"--port {args.port}: the port is in use on {host} (another world or program holds "
                    "it); name another, or leave --port out for a free one"
                )
            return live(args.port)
        # the default port if no other world holds it, else a free one; two launches at once
        # may both see it free, and then the one that lost the race moves to a free port
        free = DEFAULT_PORT != fox and transport.port_is_free(DEFAULT_PORT)
        port = DEFAULT_PORT if free else transport.free_port()
        try:
            return live(port)
        except LaunchError as exc:
            if "the port is in use" not in str(exc):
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
    from launch.run.record_recover import recover

    if args.npz is None:
        raise UsageError("say what to export, e.g. --npz")
    path = args.run_dir / "trajectory.npz" if args.npz is True else args.npz
    _recovered(recover(args.run_dir))  # a cut-short record is made whole first
    n = export_npz(args.run_dir, path)
    print(f"swarm: {n} samples of {args.run_dir} exported to {path}")
    return 0


def _recovered(r: Any) -> None:
    """One line for a record just recovered (`launch.run.record_recover.Recovered`), if any."""
    if r is not None:
        print(r.line())


def cmd_record(args: argparse.Namespace) -> int:
    from launch.run.record_recover import record_path, recover

    r = recover(args.run_dir)
    if r is None:
        print(f"swarm: {record_path(args.run_dir)} is complete; nothing to recover")
    _recovered(r)
    return 0


def _target(args: argparse.Namespace, role: str) -> Target:
    """Where a client goes: (connect, zenoh config, world), as told or found (launch/run/worlds.py)."""
    from launch.run.worlds import find_target

    return find_target(args.connect, args.zenoh_config, args.world, role)


def _wait(wait_s: float) -> float:
    """A client's --wait, checked: a finite number of seconds ≥ 0."""
    if not (math.isfinite(wait_s) and wait_s >= 0):
        raise UsageError(f"--wait must be a number of seconds ≥ 0, got {wait_s}")
    return wait_s


def _send(send: Any, msg: bytes, args: argparse.Namespace, what: str, role: str) -> int:
    """One message to the server through a client's `send`; one line says where it went."""
    connect, zenoh_config, world = _target(args, role)
    where = send(msg, world, connect, zenoh_config, _wait(args.wait))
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
    "record": cmd_record,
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
    from launch.cli_parser import parser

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
    """`args` with `--router` (a separate router process) and `--link-delay` (a relay between the
    agents and the server) folded into its placement."""
    router, link = getattr(args, "router", False), getattr(args, "link_delay", None)
    if not router and link is None:
        return args
    from launch.run.launcher import Placement

    where = args.where or Placement()
    if router:
        if args.no_acl:
            raise UsageError("--router puts access control in a router process: it cannot go with --no-acl")
        where = dataclasses.replace(where, router=True)
    if link is not None:
        if where.agent_prefix or where.host not in ("127.0.0.1", "localhost", "::1"):
            raise UsageError("--link-delay relays on loopback only: it cannot go with agents on other hosts")
        where = dataclasses.replace(where, link_delay=link)
    args.where = where
    return args


if __name__ == "__main__":
    sys.exit(main())
