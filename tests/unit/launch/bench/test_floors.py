"""The agent step's floors (launch/bench/floors.py): each is timed once per call asked for, the
ratios come from the figures given, and the machine is described. Behaviour only: the times
themselves belong in the bench's printed output."""

from __future__ import annotations

import numpy as np
import pytest

from launch.bench import floors
from swarm import arms


@pytest.fixture(scope="module")
def panda_floors() -> floors.Floors:
    n = arms.arm("panda").n
    rng = np.random.default_rng(1)
    states = np.stack([rng.uniform(-1, 1, size=(40, n)), rng.normal(size=(40, n))], axis=1)  # q, q̇
    return floors.Floors("panda", 1.5, (0.0, 0.0, 0.05), states)


@pytest.mark.parametrize("name", floors.FLOORS)
def test_each_floor_times_each_call_it_is_asked_for(panda_floors, name):
    out = np.full(40, np.nan)
    panda_floors.runs[name](0, 25, out)
    panda_floors.runs[name](25, 40, out)  # blocks continue where the last one ended
    assert np.isfinite(out).all() and (out > 0).all()
    part = np.full(40, np.nan)
    panda_floors.runs[name](10, 20, part)  # one block writes its own slots only
    assert np.isfinite(part[10:20]).all() and np.isnan(part[:10]).all() and np.isnan(part[20:]).all()


def test_compute_all_terms_runs_at_the_states_given(panda_floors):
    import pinocchio as pin

    panda_floors.compute_all_terms(39, 40, np.zeros(40))
    q, dq = panda_floors.states[39]
    data = panda_floors.model.model.createData()
    pin.computeAllTerms(panda_floors.model.model, data, q, dq)  # a fresh pass at the last state
    np.testing.assert_allclose(panda_floors.model.data.M, data.M)
    np.testing.assert_allclose(panda_floors.model.data.nle, data.nle)


def test_the_summary_is_computed_from_the_times_given():
    times = {"step": np.array([30.0, 40.0, 50.0])} | {
        name: np.array([1.0, 2.0, 3.0]) * (k + 1) for k, name in enumerate(floors.FLOORS)
    }
    s = floors.summarize(times)
    assert s["main_floor"] == floors.MAIN_FLOOR == "computeAllTerms"
    assert s["step"]["p50_us"] == 40.0
    assert [s["floor"][n]["p50_us"] for n in floors.FLOORS] == [2.0, 4.0, 6.0]
    assert s["floor_sum"]["p50_us"] == 12.0
    assert s["ratio"]["p50"] == 40.0 / 2.0  # step p50 over computeAllTerms p50
    assert s["ratio"]["p99"] == pytest.approx(np.percentile([30, 40, 50], 99) / np.percentile([1, 2, 3], 99))
    assert s["ratio_floor_sum"]["p50"] == 40.0 / 12.0
    lines = floors.describe(s)
    assert len(lines) == 2 and "computeAllTerms 2.00 / " in lines[0]
    assert "step / computeAllTerms (the main floor) ×20.00 at p50" in lines[1]


def test_the_mitigations_are_read_from_the_kernels_folder(tmp_path):
    (tmp_path / "meltdown").write_text("Not affected\n")
    (tmp_path / "mds").write_text("Vulnerable: Clear CPU buffers attempted, no microcode\n")
    (tmp_path / "spectre_v1").write_text("Mitigation: usercopy/swapgs barriers\n")
    (tmp_path / "spectre_v2").write_text("Mitigation: Retpolines; IBPB: conditional; STIBP: disabled\n")
    said = floors._mitigations(tmp_path)
    assert said == "mitigated: spectre_v1, spectre_v2 (Retpolines); vulnerable: mds; 1 not affected"
    assert floors._mitigations(tmp_path / "nosuch") == ""


def test_the_machine_is_described_in_one_line():
    m = floors.machine()
    assert all(m[k] for k in ("python", "numpy", "numba", "numba_cpu", "numba_vector_units", "cpu", "cores"))
    line = floors.machine_line(m)
    assert line.startswith("machine: ") and "\n" not in line
    assert m["numba_cpu"] in line and m["numba_vector_units"] in line
