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
    """The comparison the scenario is for: per push, with the load estimate 20 % low and 20 %
    high, and each with and without K_e (hatched), the cross drift the rejected pushes leave
    (mm of x–y travel, and yaw), and the fraction of every push's motion left 2 s after it."""
    import numpy as np

    from launch.experiments.plotting import BLUE, ORANGE, pyplot

    plt = pyplot()
    results = {r.name: fig2.analyse(r) for r in runs}
    names = list(results)
    pushes = list(next(iter(results.values())))
    rejected = [p for p in pushes if not results[names[0]][p]["followed"]]
    fig, (drift, yaw, left) = plt.subplots(1, 3, figsize=(14, 4.8), constrained_layout=True)
    width = 0.8 / len(names)
    for j, name in enumerate(names):
        run = next(r for r in runs if r.name == name)
        style = {
            "color": BLUE if name.startswith("minus") else ORANGE,
            "hatch": "//" if run.report_only else None,
            "edgecolor": "black",
            "label": f"{name} ({'no K_e, reported' if run.report_only else 'K_e, checked'})",
        }
        x = np.arange(len(rejected)) + (j - (len(names) - 1) / 2) * width
        drift.bar(x, [1000 * results[name][p]["cross_m"] for p in rejected], width, **style)
        yaw.bar(x, [np.degrees(results[name][p]["cross_rad"]) for p in rejected], width, **style)
        x = np.arange(len(pushes)) + (j - (len(names) - 1) / 2) * width
        left.bar(x, [100 * results[name][p]["remaining"] for p in pushes], width, **style)
    for ax, labels in ((drift, rejected), (yaw, rejected), (left, pushes)):
        ax.set_xticks(np.arange(len(labels)), [f"{p} push" for p in labels])
    drift.set_ylabel("x–y drift 2 s after the push (mm)")
    drift.set_title("cross drift of the rejected pushes")
    yaw.set_ylabel("yaw drift (°)")
    yaw.set_title("and about yaw")
    left.set_ylabel("motion remaining 2 s after (%)")
    left.set_title("what remains: followed stay, rejected return")
    fig.legend(*drift.get_legend_handles_labels(), loc="outside lower center", ncol=4, fontsize=8)
    fig.suptitle(
        "mismatch: the fig2 pushes with the load estimate 20 % low and 20 % high, with and without K_e"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
