"""Held-out episode sets: versioned, fingerprinted, disjoint from training and validation."""

import json

import pytest

import mjnav
from mjnav.cli import main
from mjnav.errors import MjnavError
from mjnav.eval import episodes
from mjnav.seeds import BENCHMARK_SEED_BASE, TRAIN_SEED_LIMIT, VALIDATION_SEED_BASE
from mjnav.sim.tiers import get_tier

TIERS = tuple(mjnav.TIERS)


def test_validation_seeds():
    seeds = episodes.validation_seeds("medium-v1", 3)
    assert seeds == episodes.validation_seeds("medium-v1", 3)
    assert len(seeds) == 3 and all(type(s) is int for s in seeds)
    assert all(s >= VALIDATION_SEED_BASE for s in seeds)
    with pytest.raises(MjnavError):
        episodes.validation_seeds("medium-v1", 0)


@pytest.mark.parametrize("tier", TIERS)
def test_shipped_set_is_versioned_and_disjoint(tier):
    spec = get_tier(tier)
    path = episodes.set_path(tier)
    assert path.name == f"{spec.id}.json"
    doc = json.loads(path.read_text())
    assert doc["tier"] == tier and doc["version"] == spec.version
    assert len(doc["episodes"]) == episodes.DEFAULT_EPISODES
    seeds = [e["world_seed"] for e in doc["episodes"]]
    assert len(set(seeds)) == len(seeds)
    assert min(seeds) >= BENCHMARK_SEED_BASE > TRAIN_SEED_LIMIT
    assert max(seeds) < VALIDATION_SEED_BASE
    # The first few worlds still regenerate as published.
    assert len(episodes.load_episode_set(tier, 3)) == 3


@pytest.mark.slow
@pytest.mark.parametrize("tier", TIERS)
def test_shipped_set_fully_regenerates(tier):
    assert len(episodes.load_episode_set(tier)) == episodes.DEFAULT_EPISODES


def test_fingerprint_check_catches_a_changed_world(tmp_path):
    path = episodes.write_episode_set("low-v1", 2, directory=tmp_path)
    assert len(episodes.load_episode_set("low-v1", directory=tmp_path)) == 2
    # Same tier name and version, different numbers: the generator now builds other worlds.
    changed = get_tier("low-v1", n_static=4)
    with pytest.raises(MjnavError, match="benchmark changed.*bump the version"):
        episodes.load_episode_set(changed, directory=tmp_path)
    # A bit-level fingerprint that differs alone is not a changed world: the signature decides.
    doc = json.loads(path.read_text())
    doc["episodes"][1]["fingerprint"] = "0" * 64
    path.write_text(json.dumps(doc))
    assert len(episodes.load_episode_set("low-v1", directory=tmp_path)) == 2
    # A signature moved by 1 mm is: the error names the part and the size.
    doc["episodes"][1]["signature"]["cylinders"][0] += 1e-3
    path.write_text(json.dumps(doc))
    with pytest.raises(MjnavError, match=r"world seed .* differs from the published world: cylinders "
                                         r"\(cylinder 0 at .*\) off by 1\.0e-03"):
        episodes.load_episode_set("low-v1", directory=tmp_path)
    # Only the first episode is asked for: it still matches.
    assert len(episodes.load_episode_set("low-v1", 1, directory=tmp_path)) == 1


def test_published_set_is_not_rewritten(tmp_path):
    episodes.write_episode_set("low-v1", 1, directory=tmp_path)
    with pytest.raises(MjnavError, match="bump the tier version"):
        episodes.write_episode_set("low-v1", 1, directory=tmp_path)


def test_bad_requests(tmp_path):
    with pytest.raises(MjnavError, match="no held-out episode set"):
        episodes.load_episode_set("low-v1", directory=tmp_path)
    with pytest.raises(MjnavError, match="episode count"):
        episodes.load_episode_set("low-v1", 0, verify=False)
    with pytest.raises(MjnavError, match="episode count"):
        episodes.load_episode_set("low-v1", 10_000, verify=False)
    with pytest.raises(MjnavError, match="unknown tier"):
        episodes.load_episode_set("extreme")


@pytest.mark.parametrize("content", ['{"tier": "low", "episodes": [', "[]", '{"tier": "low"}',
                                     '{"episodes": [{"world_seed": "x", "fingerprint": "f"}]}', "\xff\xfe"])
def test_a_corrupt_set_file_is_one_error_naming_it(tmp_path, capsys, content):
    (tmp_path / "low-v1.json").write_bytes(content.encode("latin-1"))
    with pytest.raises(MjnavError, match="is not a readable episode set"):
        episodes.load_episode_set("low-v1", directory=tmp_path)
    assert main(["episodes", "--tier", "low-v1", "--check", "--dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "low-v1.json is not a readable episode set" in err


def test_episodes_command_writes_a_set_atomically_and_refuses_to_rewrite(tmp_path, capsys):
    assert main(["episodes", "--tier", "low-v1", "--episodes", "2", "--dir", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "low-v1.json").read_text())
    published = json.loads(episodes.set_path("low-v1").read_text())
    assert doc["episodes"] == published["episodes"][:2]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["low-v1.json"]  # no temp file left
    assert main(["episodes", "--tier", "low-v1", "--episodes", "2", "--dir", str(tmp_path)]) == 2
    assert "not rewritten" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["--tier", "moon"], ["--tier", "low-v1", "--episodes", "0"]])
def test_episodes_command_bad_input_is_one_line(argv, capsys, tmp_path):
    assert main(["episodes", *argv, "--dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mjnav episodes: error:") and "\n" not in err


def test_episodes_command_check(capsys):
    assert main(["episodes", "--tier", "low-v1", "--check"]) == 0
    assert "low-v1: 100 episodes regenerate" in capsys.readouterr().out


def test_overwrite_is_refused_for_a_published_version_even_in_a_copy(tmp_path, capsys):
    copy = tmp_path / "low-v1.json"
    copy.write_bytes(episodes.set_path("low-v1").read_bytes())
    assert main(["episodes", "--tier", "low-v1", "--dir", str(tmp_path), "--episodes", "3", "--overwrite"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "never published" in err
    assert copy.read_bytes() == episodes.set_path("low-v1").read_bytes()
