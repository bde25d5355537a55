"""`mismatch`: the fig2 pushes with the load estimate off by ±20 %, with and without K_e.

Each variant gets fig2's metrics (prefixed with its name); the checked variants get fig2's
checks. `ke_drift_ratio` is the largest cross drift without K_e over the largest with it.
"""

from __future__ import annotations

from launch.experiments import fig2
from launch.experiments.checks import Check


def evaluate(runs) -> tuple[dict, list[Check]]:
    metrics, checks = {}, []
    for run in runs:
        m, c = fig2.evaluate([run])
        metrics.update({f"{run.name}/{k}": v for k, v in m.items()})
        if not run.report_only:
            checks += [k.renamed(f"{run.name}/{k.name}") for k in c]
    with_ke = max(metrics[f"{r.name}/cross_drift_max_m"] for r in runs if not r.report_only)
    without = [metrics[f"{r.name}/cross_drift_max_m"] for r in runs if r.report_only]
    metrics["cross_drift_with_ke_m"] = with_ke
    if without:
        metrics["cross_drift_without_ke_m"] = max(without)
        metrics["ke_drift_ratio"] = max(without) / max(with_ke, 1e-12)
    return metrics, checks


def plot(runs, path) -> None:
    fig2.plot([r for r in runs if not r.report_only][:1], path)
