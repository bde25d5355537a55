"""Figures in the paper's style: blue the applied wrench, orange the response; a pale green
background where the axis is a task (followed) dimension, pale grey where it is a null one."""

from __future__ import annotations

import os

BLUE, ORANGE = "#1f77b4", "#ff7f0e"
TASK, NULL = "#e3f4e1", "#eeeeee"


def pyplot():
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def twin(ax, t, wrench, response, wrench_label: str, response_label: str):
    """Wrench on the left axis (blue), response on the right (orange)."""
    ax.plot(t, wrench, color=BLUE, lw=1.2)
    ax.set_ylabel(wrench_label, color=BLUE)
    ax2 = ax.twinx()
    ax2.plot(t, response, color=ORANGE, lw=1.4)
    ax2.set_ylabel(response_label, color=ORANGE)
    return ax2


def from_above(ax, com, force):
    """The load's path seen from above: its CoM's sideways drift (mm) against its travel (m, so
    that a straight path does not hide its drift), orange; the leader's force along it as arrows,
    blue."""
    sideways = 1000 * (com[:, 1] - com[0, 1])
    ax.plot(com[:, 0], sideways, color=ORANGE, lw=1.6)
    s = slice(None, None, max(1, len(com) // 25))
    ax.quiver(com[s, 0], sideways[s], force[s, 0], force[s, 1], color=BLUE, width=0.004, angles="xy")
    ax.set_xlabel("x, travel (m)")
    ax.set_ylabel("y, sideways (mm)")


def shade(ax, spans, color):
    for a, b in spans:
        ax.axvspan(a, b, color=color, zorder=0, lw=0)
