"""Every scenario writes a figure: `hold` and `carry` draw theirs from a real in-process run, and
the figures show what moved (not blank, in the paper's colours)."""

from __future__ import annotations

import numpy as np
import pytest

from launch.experiments import Run, plot
from launch.experiments.plotting import BLUE, ORANGE
from launch.run.inprocess import run_inprocess, trajectory
from launch.scenarios.scenario import load_scenario, scenario_names


def _rgb(hex_color: str) -> np.ndarray:
    return np.array([int(hex_color[i : i + 2], 16) for i in (1, 3, 5)]) / 255.0


def has_colour(image: np.ndarray, hex_color: str, tol: float = 0.08) -> int:
    """Pixels within `tol` of a colour."""
    return int((np.abs(image[..., :3] - _rgb(hex_color)).max(axis=-1) < tol).sum())


@pytest.mark.parametrize("name,robots,duration", [("hold", 2, 2.0), ("carry", 2, 1.5), ("fig5", 2, 4.5)])
def test_the_figure_draws_the_leader_and_the_response(tmp_path, name, robots, duration):
    import matplotlib.image

    scn = load_scenario(name, robots=robots, duration=duration)
    scn = scn.variant(scn.variants[0]) if scn.variants else scn
    sim, _, telemetry = run_inprocess(scn, 0)
    run = Run("", scn, trajectory(sim), sim.stats() | {"wall_time_s": 1.0}, [t.stats() for t in telemetry])
    path = tmp_path / f"{name}.png"
    assert plot(name, [run], path)
    image = matplotlib.image.imread(path)
    assert image.shape[0] > 400 and image.shape[1] > 600
    assert has_colour(image, BLUE) > 200 and has_colour(image, ORANGE) > 200  # the leader, the load


def test_every_scenario_kind_has_a_figure():
    from launch import experiments

    kinds = {load_scenario(n).config.scenario.kind for n in scenario_names()}
    assert all(hasattr(experiments._module(k), "plot") for k in kinds), kinds
