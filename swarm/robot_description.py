"""Locate the Franka Panda description shipped by the `example-robot-data` package."""

from __future__ import annotations

import functools
import sys
import sysconfig
from pathlib import Path

import numpy as np

# Panda limits from the Franka Control Interface (docs/sensor-model.md); the URDF's effort limits agree.
TORQUE_LIMITS = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
TORQUE_RATE_LIMIT = 1.0  # N·m per 1 ms tick (1000 N·m/s)
VELOCITY_LIMITS = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])

# The Panda's "ready" pose (franka_ros), hand pointing down in front of the base.
NEUTRAL_Q = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])


class DescriptionNotFound(RuntimeError):
    """The example-robot-data package (or its Panda URDF) is missing."""


@functools.cache
def share_dir() -> Path:
    """The `share/` folder of example-robot-data's cmeel prefix, the target of `package://`."""
    candidates = []
    for key in ("purelib", "platlib"):
        candidates.append(Path(sysconfig.get_paths()[key]) / "cmeel.prefix" / "share")
    candidates += [Path(p) / "cmeel.prefix" / "share" for p in sys.path if p]
    for share in candidates:
        if (share / "example-robot-data" / "robots" / "panda_description" / "urdf").is_dir():
            return share
    raise DescriptionNotFound(
        "example-robot-data's Panda URDF not found; install it with `pip install example-robot-data`"
    )


def panda_dir() -> Path:
    return share_dir() / "example-robot-data" / "robots" / "panda_description"


@functools.cache
def panda_urdf_text() -> str:
    """The Panda URDF with `package://` URIs turned into absolute paths."""
    path = panda_dir() / "urdf" / "panda.urdf"
    return path.read_text().replace("package://", str(share_dir()) + "/")
