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

    result = run_train_perf("low", frames=96, num_envs=2, env_frames=8, max_steps=20, batch_size=8)
    assert result["train_frames"] >= 96 and result["updates"] > 0
    assert set(result["wall_share"]) == {"env", "policy", "torchrl_collection_overhead", "learner", "other"}
    assert set(result["env_fps"]) == {"1", "2"}
    assert "frames/s" in format_report(result)
