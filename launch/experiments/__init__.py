"""Each scenario kind's metrics, checks and figure, computed from ground truth after the run."""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass

import numpy as np

from launch.experiments.checks import Check, at_most, exactly
from launch.scenario import Scenario


@dataclass
class Run:
    """One run of a scenario (a scenario may have several variants)."""

    name: str
    cfg: Scenario  # this run's own configuration (the scenario with the variant's overrides)
    traj: dict  # the server's ground truth, from the record (swarm.record_format.trajectory)
    server: dict  # the server's counters (server.json)
    agents: list  # each agent's own counters and switch log
    report_only: bool = False  # a variant that is measured but not checked (e.g. an ablation)
    failure: dict | None = None  # who failed, what happened, when (None: nothing failed)
    complete: bool = True  # the run reached its end and its record is whole


def common_checks(runs: list[Run], metrics: dict) -> list[Check]:
    """Every run finite, with no missed command and no robot stopped beyond what the scenario
    expects (`checks.expected_stops`)."""
    finite = all(
        all(np.isfinite(v).all() for v in r.traj.values()) and not r.server["nonfinite_state"] for r in runs
    ) and all(math.isfinite(v) for v in metrics.values())
    missed = sum(r.server["missed_commands"] for r in runs)
    diverged = sum(sum(r.server.get("physics_warnings", {}).values()) for r in runs)
    stops = sum(len(r.server.get("stopped_robots", [])) for r in runs)
    expected = sum(r.cfg.checks.expected_stops for r in runs)
    failed = [r.server["failure"] for r in runs if r.server.get("failure")]
    return [
        exactly("finite", int(finite), 1),
        at_most("stopped_robots", stops, expected),
        exactly("server_failures", len(failed), 0),
        exactly("missed_commands", missed, 0),
        exactly("physics_diverged", diverged, 0),
    ]


def _module(kind: str):
    return importlib.import_module(f"launch.experiments.{kind}")


def evaluate(kind: str, runs: list[Run]) -> tuple[dict, list[Check]]:
    metrics, checks = _module(kind).evaluate(runs)
    wall = sum(r.server["wall_time_s"] for r in runs)
    metrics["rtf"] = sum(r.server["sim_time_s"] for r in runs) / wall if wall > 0 else 0.0
    return metrics, checks + common_checks(runs, metrics)


def plot(kind: str, runs: list[Run], path) -> bool:
    """Draw the scenario's figure (PNG); False if the kind has none."""
    module = _module(kind)
    if not hasattr(module, "plot"):
        return False
    module.plot(runs, path)
    return True
