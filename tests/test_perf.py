"""`mjnav perf` reports the figures the issue names (no timing assertions)."""

import json

from mjnav.cli import main


def test_perf_writes_ratio_json(tmp_path, capsys):
    out = tmp_path / "perf.json"
    assert main(["perf", "--tier", "low", "--steps", "40", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    for key in ("env_control_steps_per_s", "physics_only_control_steps_per_s", "ratio", "beams"):
        assert key in result
    assert result["beams"] == 360
    assert result["ratio"] == result["env_control_steps_per_s"] / result["physics_only_control_steps_per_s"]
    assert 0 < result["block_ratio_p10"] <= result["block_ratio_p90"]
    assert result["ratio_of_totals"] > 0
    assert "ratio" in capsys.readouterr().out


def test_perf_bad_inputs():
    assert main(["perf", "--tier", "extreme"]) == 2
    assert main(["perf", "--tier", "low", "--steps", "0"]) == 2


def test_train_perf_reports_its_fields():
    from mjnav.tools.perf_train import format_report, run_train_perf

    result = run_train_perf("low", frames=48, num_envs=2, collect_frames=8, max_steps=20, batch_size=8,
                            learning_starts=8, compile=False)
    learner = result["learner"]
    assert learner["learner_ms_per_update"] > 0 and learner["reference_ms_per_update"] > 0
    assert learner["ratio"] == learner["learner_ms_per_update"] / learner["reference_ms_per_update"]
    assert set(result["collection_fps"]) == {"sync", "async"}
    assert all(set(v) == {"1", "2"} for v in result["collection_fps"].values())
    for mode in ("sync", "async"):
        assert result["training"][mode]["frames"] >= 48 and result["training"][mode]["updates"] > 0
    assert result["resets"]["reset_ms"] > 0 and result["resets"]["world_generation_ms"] > 0
    assert "frames/s" in format_report(result)
