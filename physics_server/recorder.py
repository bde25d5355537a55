"""Ground-truth log of a run, sampled at the world-state rate and saved as one .npz file."""

from __future__ import annotations

from pathlib import Path

import numpy as np


class Recorder:
    def __init__(self):
        self.rows: dict[str, list[np.ndarray]] = {}

    def add(self, **values) -> None:
        for k, v in values.items():
            self.rows.setdefault(k, []).append(np.array(v, dtype=float))

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.stack(v) for k, v in self.rows.items()}

    def save(self, path: Path) -> None:
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, **self.arrays())  # type: ignore[arg-type]
        tmp.replace(path)
