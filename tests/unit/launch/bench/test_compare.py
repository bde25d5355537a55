"""`python -m launch.bench.compare OLD NEW`: runs compared metric by metric, on summary.json files."""

from __future__ import annotations

import copy
import json
import math

import pytest

from launch.bench.compare import compare, flatten, main, relative


def summary(**metrics) -> dict:
    m = {"load_drift_m": 0.0012, "push_peak_m": 0.004, "rtf": 1.7} | metrics
    return {
        "scenario": "hold",
        "robots": 2,
        "ticks": 3000,
        "missed_commands": 0,
        "late_commands": 0,
        "clamped_commands": 0,
        "passed": True,
        "wall_time_s": 1.8,
        "metrics": m,
        "checks": [
            {"name": "load_drift_m", "value": m["load_drift_m"], "limit": 0.005, "passed": True},
            {"name": "missed_commands", "value": 0, "limit": 0, "passed": True},
        ],
        "switches": {"run": [{"t": 14.2, "from": 0, "to": 1, "cause": "roll", "wrench": 0.8, "robot": 0}]},
        "runs": [{"name": "", "timing_us": {"tick_p50_us": 900.0}}],
    }


def write(folder, data: dict):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "summary.json").write_text(json.dumps(data))
    return folder


def pair(root, old: dict, new: dict):
    """Two run folders of the same name (runs are matched by their folder's name)."""
    return write(root / "old" / "run", old), write(root / "new" / "run", new)


def run_main(capsys, *args) -> tuple[int, str]:
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out + out.err


def test_identical_runs_are_the_same(tmp_path, capsys):
    old, new = write(tmp_path / "old" / "hold", summary()), write(tmp_path / "new" / "hold", summary())
    code, text = run_main(capsys, old, new)
    assert code == 0
    assert "same hold" in text and text.strip().endswith("same")
    assert "DIFF" not in text


def test_a_metric_off_by_a_millionth_is_a_difference(tmp_path, capsys):
    base = summary()
    changed = summary(push_peak_m=base["metrics"]["push_peak_m"] * (1 + 1e-6))
    old, new = pair(tmp_path, base, changed)
    code, text = run_main(capsys, old, new)
    assert code == 1
    assert "metric push_peak_m" in text and "DIFF" in text and "DIFFERENT" in text
    # within a looser tolerance it is the same
    code, text = run_main(capsys, old, new, "--tol", "1e-5")
    assert code == 0 and "same" in text


def test_an_absolute_floor_forgives_rounding_in_a_residual_near_zero(tmp_path, capsys):
    """A residual of 4.5e-5 that moves by 7e-14 (rounding) is 1.5e-9 apart relatively: a
    difference by default, the same within --atol 1e-12; a real change still differs."""
    base = summary(z_remaining_frac=4.4809816850838744e-05)
    rounded = summary(z_remaining_frac=4.4809816917761794e-05)
    old, new = pair(tmp_path, base, rounded)
    code, text = run_main(capsys, old, new)
    assert code == 1 and "metric z_remaining_frac (absolute 6.69e-14)" in text
    code, text = run_main(capsys, old, new, "--atol", "1e-12")
    assert code == 0 and "same run" in text and "absolute 1e-12" in text
    moved = summary(z_remaining_frac=4.4809816850838744e-05, push_peak_m=0.004 * (1 + 1e-6))
    old, new = pair(tmp_path / "b", base, moved)
    code, text = run_main(capsys, old, new, "--atol", "1e-12")
    assert code == 1 and "metric push_peak_m" in text


def test_a_run_missing_on_one_side_is_a_difference(tmp_path, capsys):
    for side in ("old", "new"):
        write(tmp_path / side / "a", summary())
    write(tmp_path / "old" / "b", summary())
    code, text = run_main(capsys, tmp_path / "old", tmp_path / "new")
    assert code == 1
    assert "DIFF b" in text and "run only in old" in text and "same a" in text
    code, text = run_main(capsys, tmp_path / "new", tmp_path / "old")
    assert code == 1 and "run only in new" in text


def test_wall_clock_figures_are_left_out(tmp_path, capsys):
    other = summary(rtf=0.3)
    other["wall_time_s"] = 99.0
    other["runs"][0]["timing_us"]["tick_p50_us"] = 5.0
    old, new = pair(tmp_path, summary(), other)
    code, text = run_main(capsys, old, new)
    assert code == 0, text
    code, text = run_main(capsys, old, new, "--ignore")
    assert code == 1 and "metric rtf" in text  # unless rtf is compared too


def test_checks_counters_and_switches_are_compared(tmp_path, capsys):
    base = summary()
    for change, where in [
        (lambda s: s["checks"][0].update(passed=False), "check load_drift_m passed"),
        (lambda s: s["checks"][0].update(limit=0.006), "check load_drift_m limit"),
        (lambda s: s.update(missed_commands=3), "missed_commands"),
        (lambda s: s["switches"]["run"][0].update(t=14.3), "switch run[0] t"),
    ]:
        other = copy.deepcopy(base)
        change(other)
        old, new = pair(tmp_path / where.replace(" ", "_"), base, other)
        code, text = run_main(capsys, old, new)
        assert code == 1 and where in text, (where, text)


def test_a_metric_only_on_one_side_is_reported(tmp_path, capsys):
    other = summary(extra_m=1.0)
    code, text = run_main(capsys, *pair(tmp_path, summary(), other))
    assert code == 1 and "only on one side: metric extra_m" in text


def test_no_summary_is_an_error(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    code, text = run_main(capsys, tmp_path / "empty", write(tmp_path / "new" / "run", summary()))
    assert code == 2 and "compare: error" in text and "no summary.json" in text


def test_relative_difference():
    assert relative(0.0, 0.0) == 0.0 and relative(2.0, 2.0) == 0.0
    assert relative(1.0, 1.0 + 1e-6) == pytest.approx(1e-6 / (1 + 1e-6))
    assert relative(-1.0, 1.0) == 2.0 and relative(math.inf, 1.0) == math.inf
    assert relative(math.nan, math.nan) == math.inf


def test_flatten_names_every_number():
    flat = flatten(summary(), {"rtf"})
    assert flat["metric load_drift_m"] == 0.0012 and "metric rtf" not in flat
    assert flat["check missed_commands passed"] == 1.0 and flat["ticks"] == 3000.0
    assert flat["switch run[0] robot"] == 0.0 and flat["switch run[0] to"] == 1.0


def test_compare_returns_a_difference_per_run(tmp_path):
    write(tmp_path / "old" / "x", summary())
    write(tmp_path / "new" / "x", summary(load_drift_m=0.0024))
    [d] = compare(tmp_path / "old", tmp_path / "new", {"rtf"})
    assert d.run == "x" and d.value == pytest.approx(0.5) and d.missing == ()
    assert d.where in ("metric load_drift_m", "check load_drift_m value")


def test_list_names_every_number_that_moved_beyond_the_tolerance(tmp_path, capsys):
    old = write(tmp_path / "old" / "hold", summary())
    write(tmp_path / "new" / "hold", summary(load_drift_m=0.0015, push_peak_m=0.00402))
    assert main([str(tmp_path / "old"), str(tmp_path / "new"), "--tol", "0.01", "--list"]) == 1
    out = capsys.readouterr().out
    # 0.0012 → 0.0015 is 20 %, as metric and as check value; 0.004 → 0.00402 is 0.5 %: not listed
    assert "    metric load_drift_m: 0.0012 -> 0.0015 (20.0%)" in out
    assert "    check load_drift_m value: 0.0012 -> 0.0015 (20.0%)" in out
    assert "push_peak_m" not in out and old.is_dir()
