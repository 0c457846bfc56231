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
