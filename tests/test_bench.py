"""`mjnav bench`: tables, JSON, plots, workers, and clear errors for bad input.

The tests run the v1 held-out sets, pinned by id (``low-v1``): bare names mean the
newest version."""

import json
import math

import pytest

from mjnav.cli import main
from mjnav.eval import bench as bench_module
from mjnav.eval.records import PHYSICS_STATS

PHYSICS_AGGREGATES = ("mean_max_roll_deg", "mean_max_pitch_deg", "mean_wheel_slip_m_s", "mean_energy_j")


def bench(capsys, *args):
    rc = main(["bench", "--no-progress", *args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_bench_table_json_and_plot(tmp_path, capsys):
    results, plot = tmp_path / "results.json", tmp_path / "plot.png"
    rc, out, _ = bench(capsys, "--tier", "low-v1", "--agents", "reactive,examples.my_agent:make_policy",
                       "--episodes", "2", "--json", str(results), "--plot", str(plot))
    assert rc == 0
    assert "Tier low-v1" in out and "2 held-out episodes" in out
    for column in bench_module.TABLE_COLUMNS:
        assert column in out
    assert "Traditional (reactive)" in out and "examples.my_agent:make_policy" in out
    doc = json.loads(results.read_text())
    assert doc["tiers"]["low-v1"]["tier_version"] == "v1" and doc["tiers"]["low-v1"]["episodes"] == 2
    assert len(doc["records"]) == 4 and doc["mjnav_version"]
    assert doc["agents"] == ["reactive", "examples.my_agent:make_policy"]
    for record in doc["records"]:
        assert all(math.isfinite(record[name]) for name in PHYSICS_STATS), record
    for agent, m in doc["tiers"]["low-v1"]["agents"].items():
        assert m["stuck"] == 0  # no stuck ending on v1
        assert m["collisions"] + m["tipovers"] + m["stuck"] + m["timeouts"] <= m["episodes"]
        ours = [r for r in doc["records"] if r["agent"] == agent]
        for key, name in zip(PHYSICS_AGGREGATES, PHYSICS_STATS):
            assert m[key] == pytest.approx(sum(r[name] for r in ours) / len(ours)), key
    assert plot.stat().st_size > 1000 and not list(tmp_path.glob(".*"))


def test_table_rows_show_every_failure_count_and_the_physics_means():
    aggregate = {"success_rate": 25.0, "success_rate_ci95": [0.0, 75.0], "spl": 0.2, "spl_ci95": [0.0, 0.6],
                 "collisions": 1, "timeouts": 0, "tipovers": 1, "stuck": 1, "navigation_time_s": 12.34,
                 "mean_max_roll_deg": 3.21, "mean_max_pitch_deg": 4.56, "mean_wheel_slip_m_s": 0.0123,
                 "mean_energy_j": 456.7}
    unmeasured = {**aggregate, **dict.fromkeys(PHYSICS_AGGREGATES, None), "navigation_time_s": None}
    document = {"tiers": {"low-v2": {"tier_version": "v2", "episode_set": "low-v2", "episodes": 4,
                                     "agents": {"astar": aggregate, "reactive": unmeasured}}}}
    lines = bench_module.format_table(document, "low-v2").splitlines()
    columns = lines[1]
    assert columns.startswith("Algorithm") and columns.rstrip().endswith("Energy (J)")
    positions = [columns.index(c) for c in bench_module.TABLE_COLUMNS]
    assert positions == sorted(positions)  # in TABLE_COLUMNS order
    # Timeouts, tip-overs, stuck, then the means of max roll, max pitch, slip, energy.
    assert lines[3].split()[-7:] == ["0", "1", "1", "3.2", "4.6", "0.012", "457"]
    assert lines[4].split()[-7:] == ["0", "1", "1", "-", "-", "-", "-"]  # not measured: a dash


def _results_with_1_and_2_workers(tmp_path, capsys, *args):
    docs = []
    for workers in ("1", "2"):
        path = tmp_path / f"w{workers}.json"
        rc, _, _ = bench(capsys, *args, "--workers", workers, "--json", str(path))
        assert rc == 0
        docs.append(json.loads(path.read_text()))
    return docs


@pytest.mark.slow
def test_workers_2_equals_workers_1(tmp_path, capsys):
    one, two = _results_with_1_and_2_workers(
        tmp_path, capsys, "--tier", "all-v1", "--agents", "astar,qlearning", "--episodes", "3")
    assert one["records"] == two["records"]
    assert one["tiers"] == two["tiers"]


def test_tier_all_adds_success_rate_table(capsys):
    rc, out, _ = bench(capsys, "--tier", "all-v1", "--agents", "reactive", "--episodes", "1")
    assert rc == 0
    assert "Success Rate (%) by tier" in out
    for tier in ("low-v1", "medium-v1", "high-v1"):
        assert tier in out


@pytest.mark.parametrize("args, message", [
    (["--tier", "extreme"], "unknown tier 'extreme'"),
    (["--agents", "nope"], "unknown agent 'nope'"),
    (["--agents", "no_such_pkg.mod:make_policy"], "does not import"),
    (["--agents", "examples.my_agent:nothing"], "has no callable"),
    (["--episodes", "0"], "--episodes must be a positive integer"),
    (["--episodes", "abc"], "--episodes must be a positive integer"),
    (["--episodes", "100000", "--agents", "reactive"], "episode count must be an integer in 1..100"),
    (["--workers", "0"], "--workers must be a positive integer"),
    (["--agents", ","], "at least one agent"),
])
def test_bad_inputs_fail_clearly(capsys, args, message):
    rc, _, err = bench(capsys, "--tier", "low-v1", *args) if "--tier" not in args else bench(capsys, *args)
    assert rc != 0
    assert message in err
    assert err.count("\n") == 1  # one line, no traceback


def test_policy_without_action_fails_clearly(tmp_path, capsys):
    plugin = tmp_path / "silent_agent.py"
    plugin.write_text("def make_policy(tier):\n    return lambda td: td\n")
    rc, _, err = bench(capsys, "--tier", "low-v1", "--agents", f"{plugin}:make_policy", "--episodes", "1")
    assert rc == 2 and "wrote no 'action'" in err


def test_workers_2_equals_workers_1_small(tmp_path, capsys):
    docs = _results_with_1_and_2_workers(
        tmp_path, capsys, "--tier", "low-v1", "--agents", "reactive", "--episodes", "2")
    assert docs[0]["records"] == docs[1]["records"]


def test_bench_videos_need_a_directory():
    assert main(["bench", "--tier", "low-v1", "--agents", "reactive", "--episodes", "1", "--videos", "2"]) == 2


@pytest.mark.slow
def test_bench_records_the_scored_episode(tmp_path, capsys):
    assert main(["bench", "--tier", "low-v1", "--agents", "reactive", "--episodes", "1", "--no-progress",
                 "--video-dir", str(tmp_path), "--videos", "1"]) == 0
    out = capsys.readouterr().out
    video = tmp_path / "low-v1_reactive_ep000.mp4"
    assert video.is_file() and video.stat().st_size > 10_000
    assert "video:" in out and "differs" not in out
