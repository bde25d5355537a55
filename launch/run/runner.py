"""`swarm run SCENARIO`: launch, play the scenario to completion, write DIR/summary.json (and
the scenario's figure, DIR/<scenario>.png). A scenario with `[[variants]]` runs once per
variant, each in DIR/<variant>/, and is judged on all of them together.

The summary is written whatever happens: a child's death, Ctrl-C, a timeout. Its `failure`
says who failed, what happened and when; its checks are computed on what was recorded, and are
marked `incomplete` when the run was cut short (such a run never passes).
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from launch.experiments import Run, evaluate, plot, team_report
from launch.experiments.checks import Check, exactly
from launch.run.launcher import Placement, Swarm
from launch.run.progress import Progress
from launch.run.record import Record, RecordError, read_record, trajectory
from launch.run.record_recover import is_complete, recover
from launch.run.text import counted
from launch.scenarios.scenario import Scenario, Variant
from swarm import record_format as fmt
from swarm.config import CONTROL_PERIOD_S
from swarm.errors import LaunchError, write_failure

log = logging.getLogger("swarm")

# wall time a run may take before it is stopped as a failure: generous for a slow machine
TIMEOUT_BASE_S = 120.0  # s, start-up and shut-down
TIMEOUT_PER_SIM_S = 50.0  # wall s per sim s: a real-time factor down to 0.02


def default_timeout(duration: float) -> float:
    return TIMEOUT_BASE_S + TIMEOUT_PER_SIM_S * duration


def run_once(
    scn: Scenario,
    out: Path,
    seed: int,
    name: str,
    acl: bool = True,
    where: Placement | None = None,
    timeout: float | None = None,
    progress: bool = False,
) -> Run:
    """One run into `out`; a failure (a child's death, Ctrl-C, the timeout) ends it early and is
    recorded in the returned Run, never raised."""
    duration = scn.duration
    label = f"{scn.name}{'/' + name if name else ''}"
    t0 = time.perf_counter()
    failure: dict[str, Any] | None = None
    line: Progress | None = None
    try:
        with Swarm(scn, out, seed=seed, duration=duration, acl=acl, where=where) as swarm:
            log.info(
                f"swarm: {label}: server and {counted(swarm.n, 'agent')} ready "
                f"({time.perf_counter() - t0:.1f} s), running {duration:g} s of sim time"
            )
            if progress:
                line = Progress(swarm.session, swarm.world, swarm.n, duration, label)
            try:
                swarm.wait_server(
                    timeout if timeout is not None else default_timeout(duration),
                    line.update if line is not None else None,
                )
            finally:
                if line is not None:
                    line.close()
    except LaunchError as exc:
        failure = {"who": exc.who, "what": str(exc)}
    except KeyboardInterrupt:
        failure = {"who": "user", "what": "interrupted (Ctrl-C or SIGTERM)"}
    wall = time.perf_counter() - t0
    if failure is not None:
        failure["wall_s"] = round(wall, 3)
        log.error(f"swarm: {label}: {failure['who']}: {failure['what']}")
    return load_run(out, scn, name, failure, wall)


def load_run(
    out: Path, scn: Scenario, name: str = "", failure: dict[str, Any] | None = None, wall: float = 0.0
) -> Run:
    """A run from its folder: the ground truth and the agents' logs from the record
    (DIR/record.mcap), the server's counters from DIR/server.json, each agent's counters from
    DIR/agents/agent<i>.stats.json (a lost agent has none). Whatever is missing (a run cut
    short) is taken from what the record holds, and the run is marked incomplete."""
    n = scn.robots
    cut = False  # the record was cut short (a killed server): made whole first (record_recover)
    try:
        if (out / fmt.RECORD_FILE).is_file() and not is_complete(out / fmt.RECORD_FILE):
            try:
                r = recover(out)
                cut = r is not None
                if r is not None:
                    log.info(r.line())
            except OSError as exc:  # no room for the rewrite: the cut file is read as it is
                cut = True
                why = write_failure(exc, out / fmt.RECORD_FILE.replace(".mcap", ".mcap.recovering"))
                log.error(
                    f"swarm: the cut-short record cannot be rewritten whole ({why}); read to its last chunk"
                )
        rec: Record | None = read_record(out)
    except RecordError as exc:
        rec = None
        failure = failure or {"who": "server", "what": str(exc)}
    traj = trajectory(rec) if rec is not None else {}
    sim_t = float(traj["t"][-1]) if len(traj.get("t", ())) else 0.0
    events = rec.messages.get(fmt.EVENTS, []) if rec is not None else []
    server_json = out / "server.json"
    try:
        server = json.loads(server_json.read_text()) if server_json.is_file() else None
    except ValueError:  # written in part (a full disk): as if the server wrote none
        server = None
        failure = failure or {"who": "server", "what": _last_error(out) or f"{server_json} is cut short"}
    if server is None:
        server = _server_from_record(events, scn, sim_t, wall)
        failure = failure or {"who": "server", "what": "the server wrote no counters (it was killed?)"}
    agents = []
    for i in range(n):
        stats = out / "agents" / f"agent{i}.stats.json"
        try:
            a = json.loads(stats.read_text()) if stats.is_file() else {"id": i, "lost": True}
        except ValueError:  # written in part (a full disk): as if it wrote none
            a = {"id": i, "lost": True}
        a["switches"] = fmt.switches(events, i)
        a["logs"] = fmt.agent_logs(rec.messages.get(fmt.robot_agent(i), []) if rec is not None else [])
        agents.append(a)
    if failure is not None:
        failure.setdefault("sim_t", round(sim_t, 3))
        failure.setdefault("wall_s", round(wall, 3))
    ran_out = sim_t < scn.duration - 2 * (1.0 / scn.config.server.state_rate_hz)
    complete = failure is None and rec is not None and rec.complete and not cut and not ran_out
    if failure is None and not complete:
        cut = cut or (rec is not None and not rec.complete)
        what = "the record is cut short" if cut else "the run ended early"
        failure = {
            "who": "server",
            "what": f"{what} (at t={sim_t:.3f} s of {scn.duration:g} s)",
            "sim_t": sim_t,
        }
    return Run(name, scn, traj, server, agents, failure=failure, complete=complete)


def _last_error(out: Path) -> str | None:
    """The server's last error line in its log (DIR/logs/server.log), without its prefix: what
    it said when it could not write its counters."""
    try:
        lines = (out / "logs" / "server.log").read_text(errors="replace").splitlines()
    except OSError:
        return None
    for line in reversed(lines):
        if line.startswith("swarm-server: error at t="):
            return line.split(": ", 2)[-1]
    return None


def _server_from_record(
    events: list[dict[str, Any]], scn: Scenario, sim_t: float, wall: float
) -> dict[str, Any]:
    """The server's counters as far as the record's events tell them (the server wrote none)."""
    dt = CONTROL_PERIOD_S
    stops = [
        {"robot": e["robot"], "t": e["t"], "tick": round(e["t"] / dt), "reason": e["data"]["reason"]}
        for e in events
        if e["kind"] == fmt.STOP
    ]
    return {
        "ticks": round(sim_t / dt),
        "sim_time_s": sim_t,
        "wall_time_s": wall,
        "rtf": sim_t / wall if wall > 0 else 0.0,
        "mode": scn.config.server.mode,
        "missed_commands": 0,
        "late_commands": 0,
        "clamped_commands": 0,
        "duplicate_commands": 0,
        "rejected_messages": {},
        "stopped_robots": stops,
        "resets": [],
        "missed_by_robot": [],
        "command_ages": [],
        "skipped_ticks": 0,
        "overruns": 0,
        "nonfinite_state": False,
        "physics_warnings": {},
        "timing": {},
        "failure": None,
        "from_record": True,
    }


def _evaluate(kind: str, runs: list[Run]) -> tuple[dict, list[Check]]:
    """The scenario's metrics and checks; a run cut short may not have what a metric needs, and
    then the checks say so instead of the error reaching the user."""
    try:
        return evaluate(kind, runs)
    except Exception as exc:
        if all(r.complete for r in runs):
            raise
        log.warning(f"swarm: the checks cannot be computed on what was recorded: {exc or 'no message'}")
        log.debug("swarm: (the error was %s)", type(exc).__name__)
        wall = sum(r.server.get("wall_time_s", 0.0) for r in runs)
        sim = sum(r.server.get("sim_time_s", 0.0) for r in runs)
        return {"rtf": sim / wall if wall > 0 else 0.0}, [exactly("evaluable", 0, 1)]


def run_scenario(
    scn: Scenario,
    out: Path,
    seed: int,
    acl: bool = True,
    where: Placement | None = None,
    timeout: float | None = None,
    progress: bool = False,
    play: Callable[[Scenario, Path, int, str], Run] | None = None,
) -> dict:
    """Every variant of `scn` into `out`, judged together; writes and returns the summary. Each
    variant runs over real processes (`run_once`), or through `play(scenario, folder, seed, name)`
    when given (`launch.run.inprocess.play_inprocess`: the same messages in one process), which
    leaves the same files in the folder."""
    variants = scn.variants or (Variant(""),)
    runs: list[Run] = []
    for v in variants:
        folder = out / v.name if v.name else out
        if play is None:
            runs.append(run_once(scn.variant(v), folder, seed, v.name, acl, where, timeout, progress))
        else:
            runs.append(play(scn.variant(v), folder, seed, v.name))
        if runs[-1].failure is not None and runs[-1].failure["who"] == "user":
            break  # interrupted: the variants not yet run are not started
    for r, v in zip(runs, variants):
        r.report_only = v.report_only
    kind = scn.kind
    metrics, checks = _evaluate(kind, runs)
    complete = all(r.complete for r in runs) and len(runs) == len(variants)
    figure = out / f"{scn.name}.png"
    has_figure = False
    if complete:
        has_figure = plot(kind, runs, figure)
    failures = [r.failure | {"run": r.name} if r.name else r.failure for r in runs if r.failure]
    total = lambda key: sum(r.server.get(key, 0) for r in runs)  # noqa: E731
    summary = {
        "scenario": scn.name,
        "robots": scn.robots,
        "mode": scn.config.server.mode,
        "seed": seed,
        "complete": complete,
        "failure": failures[0] if failures else None,
        "sim_time_s": total("sim_time_s"),
        "wall_time_s": total("wall_time_s"),
        "rtf": metrics["rtf"],
        "ticks": total("ticks"),
        "missed_commands": total("missed_commands"),
        "late_commands": total("late_commands"),
        "clamped_commands": total("clamped_commands"),
        "duplicate_commands": total("duplicate_commands"),
        "rejected_messages": _merge_counts(r.server.get("rejected_messages", {}) for r in runs),
        "stopped_robots": {r.name or "run": r.server.get("stopped_robots", []) for r in runs},
        "resets": {r.name or "run": r.server.get("resets", []) for r in runs},
        "missed_by_robot": {r.name or "run": r.server.get("missed_by_robot", []) for r in runs},
        # per robot, how many applied commands had each age (ticks) and how many ticks held
        "command_ages": {r.name or "run": r.server.get("command_ages", []) for r in runs},
        "skipped_ticks": total("skipped_ticks"),
        "overruns": total("overruns"),
        "failures": [r.server["failure"] for r in runs if r.server.get("failure")],
        "agents_lost": {r.name or "run": [a["id"] for a in r.agents if a.get("lost")] for r in runs},
        "metrics": metrics,
        "checks": [
            {"name": c.name, "value": c.value, "limit": c.limit, "bound": c.bound}
            | {"passed": c.passed and complete}
            | ({"incomplete": True} if not complete else {})
            for c in checks
        ],
        "passed": complete and all(c.passed for c in checks),
        "team": _team(runs),
        "switches": {
            r.name or "run": [s | {"robot": a["id"]} for a in r.agents for s in a["switches"]] for r in runs
        },
        "figure": str(figure) if has_figure else None,
        "record": [str((out / r.name if r.name else out) / fmt.RECORD_FILE) for r in runs],
        "access_control": acl,
        "link": _link(out, runs) if where is not None and where.link_delay is not None else None,
        "runs": [
            {
                "name": r.name,
                "complete": r.complete,
                "ticks": r.server.get("ticks", 0),
                "rtf": r.server.get("rtf", 0.0),
                "timing_us": r.server.get("timing", {}),
                "agents": [{k: v for k, v in a.items() if k != "logs"} for a in r.agents],
            }
            for r in runs
        ],
    }
    try:
        (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default))
    except OSError as exc:  # the caller prints the summary's essentials on the terminal anyway
        log.error(f"swarm: error: {write_failure(exc, out / 'summary.json')}")
        (out / "summary.json").unlink(missing_ok=True)  # no half-written file in its place
        summary["summary_written"] = False
    return summary


def _link(out: Path, runs: list[Run]) -> dict[str, Any]:
    """Each run's relay between its agents and its server (`--link-delay`): its settings and
    measured holds (DIR/relay.json), None where it wrote none."""
    paths = {r.name or "run": (out / r.name if r.name else out) / "relay.json" for r in runs}
    return {name: json.loads(p.read_text()) if p.is_file() else None for name, p in paths.items()}


def _team(runs: list[Run]) -> list[dict]:
    """Each robot's own figures (`experiments.team_report`); none for a run cut short."""
    try:
        return team_report(runs)
    except Exception as exc:  # a run cut short may lack what the report needs
        log.warning(f"swarm: no per-robot report: {exc or 'no message'}")
        log.debug("swarm: (the error was %s)", type(exc).__name__)
        return []


def _json_default(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    try:
        return float(v)
    except (TypeError, ValueError):
        return str(v)


def _merge_counts(counts: Iterable[dict[str, int]]) -> dict[str, int]:
    out: dict[str, int] = {}
    for c in counts:
        for k, v in c.items():
            out[k] = out.get(k, 0) + v
    return out
