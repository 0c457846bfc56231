"""scripts/dqn_experiments.py: every run family is a command ``mjnav train`` accepts.

The families are the ablation and the shipped candidates of issues 20 and 21; a family
whose flags no longer parse (a renamed flag, a bad choice) would fail only hours into a
launch, so each is parsed here and turned into the DQNConfig the trainer would use.
"""
import importlib.util
from pathlib import Path

import pytest

from mjnav.cli import build_parser
from mjnav.commands.train import _dqn_config

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location("dqn_experiments", ROOT / "scripts" / "dqn_experiments.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


EXPERIMENTS = _script()


@pytest.mark.parametrize("family", sorted(EXPERIMENTS.PIECES))
def test_every_family_parses_into_a_config(family, tmp_path):
    flags = EXPERIMENTS.flags_of(f"{family}-s3")
    args = build_parser().parse_args(["train", "--agent", "dqn", *flags, "--out", str(tmp_path / "run")])
    config = _dqn_config(args)
    assert config.seed == 3
    assert config.tier == flags[flags.index("--tier") + 1]


def test_the_pd_all_families_are_their_base_plus_the_four_pieces():
    """pd-all and v2pd-all add the same four pieces to planner-demo and v2planner-demo."""
    pieces = EXPERIMENTS.PIECES
    for base, combined in (("planner-demo", "pd-all"), ("v2planner-demo", "v2pd-all")):
        assert pieces[combined][:len(pieces[base])] == pieces[base]
        assert pieces[combined][len(pieces[base]):] == pieces["pd-all"][len(pieces["planner-demo"]):]
    v1 = _dqn_config(build_parser().parse_args(["train", "--agent", "dqn", *EXPERIMENTS.flags_of("pd-all-s0")]))
    assert (v1.dueling, v1.n_steps, v1.curriculum, v1.near_obstacle_penalty) == (True, 3, True, -1.0)


def test_a_bad_run_name_is_one_line():
    with pytest.raises(SystemExit, match="run names look like"):
        EXPERIMENTS.flags_of("no-such-family-s0")


def test_the_long_family_is_pd_all_with_more_episodes():
    """pd-all-long differs from pd-all in its episode count only."""
    pieces = EXPERIMENTS.PIECES
    assert pieces["pd-all-long"] == [*pieces["pd-all"], "--episodes", "9000"]
    config = _dqn_config(build_parser().parse_args(["train", "--agent", "dqn", *EXPERIMENTS.flags_of("pd-all-long-s0")]))
    assert config.episodes == 9000


def test_the_stuck_family_is_v2pd_all_with_the_stuck_penalty():
    pieces = EXPERIMENTS.PIECES
    assert pieces["v2pd-stuck"] == [*pieces["v2pd-all"], "--stuck-penalty", "-120"]
    config = _dqn_config(build_parser().parse_args(["train", "--agent", "dqn", *EXPERIMENTS.flags_of("v2pd-stuck-s0")]))
    assert config.stuck_penalty == -120.0 and config.tier == "all-v2"


def test_the_stall_family_is_v2pd_all_with_the_stall_penalty():
    pieces = EXPERIMENTS.PIECES
    assert pieces["v2pd-stall"] == [*pieces["v2pd-all"], "--stall-penalty", "-1", "--stall-after", "30"]
    config = _dqn_config(build_parser().parse_args(["train", "--agent", "dqn", *EXPERIMENTS.flags_of("v2pd-stall-s0")]))
    assert (config.stall_penalty, config.stall_after, config.stuck_penalty, config.tier) == (-1.0, 30, 0.0, "all-v2")


def test_the_rate_family_is_pd_all_with_the_scan_rate_block():
    pieces = EXPERIMENTS.PIECES
    assert pieces["pd-all-rate"][:len(pieces["pd-all"])] == pieces["pd-all"]
    config = _dqn_config(build_parser().parse_args(["train", "--agent", "dqn", *EXPERIMENTS.flags_of("pd-all-rate-s0")]))
    planner = _dqn_config(build_parser().parse_args(["train", "--agent", "dqn", *EXPERIMENTS.flags_of("pd-all-s0")]))
    assert config.observations == (*planner.observations, "scan_rate") and config.tier == "all-v1"
    assert (config.dueling, config.n_steps, config.curriculum) == (planner.dueling, planner.n_steps, planner.curriculum)


def test_the_movers_family_is_pd_all_with_the_movers_block():
    pieces = EXPERIMENTS.PIECES
    assert pieces["pd-all-movers"][:len(pieces["pd-all"])] == pieces["pd-all"]
    config = _dqn_config(build_parser().parse_args(["train", "--agent", "dqn", *EXPERIMENTS.flags_of("pd-all-movers-s0")]))
    planner = _dqn_config(build_parser().parse_args(["train", "--agent", "dqn", *EXPERIMENTS.flags_of("pd-all-s0")]))
    assert config.observations == (*planner.observations, "movers") and config.tier == "all-v1"
    assert (config.dueling, config.n_steps, config.curriculum) == (planner.dueling, planner.n_steps, planner.curriculum)
    v2 = _dqn_config(build_parser().parse_args(["train", "--agent", "dqn", *EXPERIMENTS.flags_of("v2pd-movers-s0")]))
    v2_all = _dqn_config(build_parser().parse_args(["train", "--agent", "dqn", *EXPERIMENTS.flags_of("v2pd-all-s0")]))
    assert v2.observations == (*v2_all.observations, "movers") and v2.tier == v2_all.tier == "all-v2"
    same = {k: v for k, v in v2.to_dict().items() if k != "observations"}
    assert same == {k: v for k, v in v2_all.to_dict().items() if k != "observations"}


def test_the_map_family_is_v2pd_all_wide_with_the_local_map_block():
    wide = _dqn_config(build_parser().parse_args(["train", "--agent", "dqn",
                                                  *EXPERIMENTS.flags_of("v2pd-all-wide-s0")]))
    mapped = _dqn_config(build_parser().parse_args(["train", "--agent", "dqn",
                                                    *EXPERIMENTS.flags_of("v2pd-map-wide-s0")]))
    assert mapped.observations == (*wide.observations, "local_map") and mapped.tier == "all-v2"
    same = {k: v for k, v in mapped.to_dict().items() if k != "observations"}
    assert same == {k: v for k, v in wide.to_dict().items() if k != "observations"}


def test_the_gate_family_is_v2pd_map_wide_with_the_action_mask():
    mapped = _dqn_config(build_parser().parse_args(["train", "--agent", "dqn",
                                                    *EXPERIMENTS.flags_of("v2pd-map-wide-s0")]))
    gated = _dqn_config(build_parser().parse_args(["train", "--agent", "dqn",
                                                   *EXPERIMENTS.flags_of("v2pd-gate-wide-s0")]))
    assert gated.observations == (*mapped.observations, "action_mask")
    same = {k: v for k, v in gated.to_dict().items() if k != "observations"}
    assert same == {k: v for k, v in mapped.to_dict().items() if k != "observations"}


def test_archive_and_restore_carry_a_run_to_a_new_checkout(tmp_path):
    """What a lost run folder leaves: the archive (committed) brings it back, resumable."""
    from mjnav.training.dqn import DQNConfig, train

    root, dest = tmp_path / "runs", tmp_path / "archive"
    train(DQNConfig(episodes=2, tier="low", max_steps=10, num_envs=2, frames_per_batch=4, batch_size=4,
                    learning_starts=0, checkpoint_every=50, eval_episodes=0, collector="sync", compile=False),
          out_dir=root / "tiny-s0", progress=False)
    (root / "tiny-s0" / "heldout-3000ep.json").write_text("{}")
    (kept,) = EXPERIMENTS.archive(root, ["tiny-s0"], dest)
    names = sorted(str(p.relative_to(kept)) for p in kept.rglob("*") if p.is_file())
    assert "checkpoint/lean.pt" in names and "checkpoint/last.pt" not in names
    assert {"config.json", "summary.json", "heldout-3000ep.json"} <= set(names)
    assert any(n.startswith("log/") for n in names)
    import shutil
    shutil.rmtree(root / "tiny-s0")
    assert EXPERIMENTS.restore(root, ["tiny-s0"], dest) == [root / "tiny-s0"]
    assert EXPERIMENTS.command(root, "tiny-s0")[-2:] == ["--resume", str(root / "tiny-s0")]
    # --episodes reaches a resumed run as its new total (it was once dropped, and the run exited at once)
    assert EXPERIMENTS.command(root, "tiny-s0", episodes=4)[-4:] == ["--episodes", "4", "--resume",
                                                                    str(root / "tiny-s0")]
    assert EXPERIMENTS.restore(root, ["tiny-s0"], dest) == []  # a run already there is left alone
    with pytest.raises(SystemExit, match="no archived run"):
        EXPERIMENTS.restore(root, ["other-s0"], dest)


def test_heldout_tag_names_a_second_read_and_never_repeats_one(tmp_path, monkeypatch):
    import json

    calls = []

    def fake_bench(cmd, **kwargs):  # what mjnav bench --json writes, one agent per tier
        calls.append(cmd)
        out = cmd[cmd.index("--json") + 1]
        tiers = {f"{t}-v2": {"agents": {"dqn": {"success_rate": 50.0, "spl": 0.5}}} for t in ("low", "medium", "high")}
        open(out, "w").write(json.dumps({"tiers": tiers}))

    monkeypatch.setattr(EXPERIMENTS.subprocess, "run", fake_bench)
    (tmp_path / "v2x-s0").mkdir()
    (tmp_path / "v2x-s0" / "heldout.json").write_text(json.dumps({"tiers": {}}))  # the first read
    table = EXPERIMENTS.heldout(tmp_path, ["v2x-s0"], workers=1, tag="3000ep")
    assert (tmp_path / "v2x-s0" / "heldout-3000ep.json").is_file() and len(calls) == 1
    assert "50.0 / 0.50" in table
    EXPERIMENTS.heldout(tmp_path, ["v2x-s0"], workers=1, tag="3000ep")
    assert len(calls) == 1, "a read already made is reused"


@pytest.mark.parametrize("wide_family, base_family, tier", [("pd-all-movers-wide", "pd-all-movers", "all-v1"),
                                                             ("v2pd-all-wide", "v2pd-all", "all-v2")])
def test_a_wide_family_is_its_base_with_a_wider_network(wide_family, base_family, tier):
    pieces = EXPERIMENTS.PIECES
    assert pieces[wide_family] == [*pieces[base_family], "--hidden", "256", "256"]
    parse = build_parser().parse_args
    wide = _dqn_config(parse(["train", "--agent", "dqn", *EXPERIMENTS.flags_of(f"{wide_family}-s1")]))
    base = _dqn_config(parse(["train", "--agent", "dqn", *EXPERIMENTS.flags_of(f"{base_family}-s1")]))
    assert wide.hidden == (256, 256) and base.hidden != wide.hidden
    assert wide.observations == base.observations and wide.tier == base.tier == tier
    assert wide.seed == base.seed == 1
