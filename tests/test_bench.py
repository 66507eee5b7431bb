"""The speed benchmark's bookkeeping (its figures are quoted in notes, never asserted as timings)."""

from __future__ import annotations

import pytest

from harness import bench


@pytest.mark.slow
def test_trial_figures_account_for_every_second_of_a_step():
    figures = bench.trial_figures("smoke", "oracle", "parallel", attempts=3, repeats=2)
    assert figures["steps"] == 3 and figures["repeats"] == 2
    assert figures["same_rows_every_repeat"]
    parts = sum(figures[f"{part}_seconds_per_step"] for part in ("physics", "rendering", "policy", "overhead"))
    # Medians of the parts need not add up to the median wall exactly; each run's parts do.
    assert parts == pytest.approx(figures["wall_seconds_per_step"], rel=0.5)
    assert figures["physics_seconds_per_step"] > 0 and figures["physics_steps_per_step"] > 0
    assert figures["raw_mj_step_per_second_in_loop"] > figures["harness_physics_steps_per_second"]
    assert len(figures["overhead_fraction_each_run"]) == 2
    assert 0 < figures["depth_noise_seconds_per_step"] < figures["overhead_seconds_per_step"]  # a part of it


def test_the_trial_table_checks_each_target():
    case = {"protocol": "single", "policy": "oracle", "gripper": "parallel", "steps": 20, "executed": 18,
            "wall_seconds_per_step": 0.3, "physics_seconds_per_step": 0.25, "rendering_seconds_per_step": 0.01,
            "policy_seconds_per_step": 0.01, "overhead_seconds_per_step": 0.03, "overhead_fraction": 0.1,
            "overhead_fraction_each_run": [0.09, 0.1, 0.11], "harness_over_raw_physics_time": 1.1,
            "peak_rss_mb": 900.0}
    assert not bench.trial_table({"trial_a": {**case, "overhead_fraction": 0.03}})[0]["targets met"]  # not under 3 %
    row = bench.trial_table({"trial_a": {**case, "overhead_fraction": 0.029}, "machine": {}})
    assert len(row) == 1 and row[0]["targets met"] and row[0]["overhead %"] == 2.9
    heavy = {**case, "overhead_fraction": 0.02, "peak_rss_mb": 2000.0}
    assert not bench.trial_table({"trial_a": heavy})[0]["targets met"]


def test_the_attempt_table_reads_a_run_without_a_baseline(monkeypatch):
    case = {"workload": "single", "gripper": "parallel", "attempts": 60, "cpu_seconds_per_attempt_median": 0.068,
            "physics_steps_per_attempt_median": 1403.0, "sim_seconds_per_attempt_median": 2.81,
            "cpu_seconds_per_step_mean": 0.17}

    class _Done:
        def wait(self):
            return 0

    def fake_script(name, arguments, source):
        import json
        from pathlib import Path

        Path(arguments[arguments.index("--out") + 1]).write_text(json.dumps({"cases": [case]}))
        return _Done()

    monkeypatch.setattr(bench, "_script", fake_script)
    figures = bench.attempt_figures(None)
    assert figures["baseline"] == [] and figures["baseline_revision"] is None
    (row,) = bench.attempt_table(figures)
    assert row["CPU s/attempt now"] == 0.068 and "CPU s/attempt before" not in row


def test_bench_figures_go_to_a_json_file_whatever_out_is_named(tmp_path, monkeypatch):
    from harness import cli

    written = []

    def fake_run(out, parts, baseline):
        written.append(out)
        out.write_text("{}")
        return {}

    monkeypatch.setattr(bench, "run", fake_run)
    for name, expected in (("figures.json", "figures.json"), ("bench", "bench.json"), ("b.txt", "b.txt.json")):
        assert cli.main(["bench", "--parts", "scene", "--out", str(tmp_path / name)]) == 0
        assert written[-1] == tmp_path / expected
