"""Headless video: clips render through EGL, frames show the world, errors are clear.

Small frames (160x120) and short episodes keep this cheap on a CPU through Mesa.
``tests/conftest.py`` sets ``MUJOCO_GL=egl`` before mujoco is imported.
"""

from __future__ import annotations

import argparse

import imageio_ffmpeg
import numpy as np
import pytest
import torch

import mjnav
from mjnav.errors import MjnavError
from mjnav.seeds import BENCHMARK_SEED_BASE

W, H = 160, 120
EMPTY = dict(n_static=0, n_moving=0, n_debris_patches=0, n_passages=0, n_chicanes=0)


def forward_policy(td):
    """Always drive forward."""
    td["action"] = torch.tensor(0)
    return td


def _render_module():
    from mjnav.tools import render
    return render


def _read_video(path):
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader]
    return meta, frames


def test_short_clip_renders_headless(tmp_path):
    render = _render_module()
    env = mjnav.make_env("low", world_seeds=[BENCHMARK_SEED_BASE], max_steps=6)
    out = tmp_path / "clip.mp4"
    summary = render.record_episode_video(env, forward_policy, out, view="both", width=W, height=H,
                                          agent_name="forward", progress=False)
    assert out.is_file() and out.stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4"]  # no partial file left
    assert summary["frames"] == summary["record"]["steps"] + 1 == 7
    assert summary["fps"] == pytest.approx(1 / env.task.spec.control_dt)
    assert (summary["width"], summary["height"]) == (2 * W, H)
    meta, frames = _read_video(out)
    assert meta["fps"] == pytest.approx(summary["fps"])
    assert len(frames) == summary["video_frames"]
    assert frames[0].shape == (H, 2 * W, 3)
    for frame in frames:
        assert frame.std() > 10  # not blank
    # The robot drove: the chase view behind it changes over the clip.
    assert np.abs(frames[0].astype(int) - frames[summary["frames"] - 1]).mean() > 1.0


def test_frames_are_not_blank_and_change_over_time():
    render = _render_module()
    env = mjnav.make_env("low", world_seeds=[BENCHMARK_SEED_BASE + 1], max_steps=20)
    timestep = env.reset()
    with render.EpisodeRenderer(env, "chase", W, H) as renderer:
        first = renderer.frame(timestep)
        for _ in range(8):
            timestep = env.step(0)
        later = renderer.frame(timestep)
    assert first.shape == (H, W, 3) and first.dtype == np.uint8
    for frame in (first, later):
        assert frame.std() > 10
        assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 50
    assert np.abs(first.astype(int) - later).mean() > 2.0


def test_top_view_shows_each_episodes_world():
    """Two seeds differ; a renderer reused across resets shows the new world (the
    heightfield is re-uploaded), exactly as a fresh renderer does."""
    render = _render_module()
    seeds = [BENCHMARK_SEED_BASE + 2, BENCHMARK_SEED_BASE + 3]
    env = mjnav.make_env("medium", world_seeds=seeds)
    with render.EpisodeRenderer(env, "top", W, H) as renderer:
        frame_a = renderer.frame(env.reset())
        frame_b = renderer.frame(env.reset())
    assert np.abs(frame_a.astype(int) - frame_b).mean() > 2.0
    fresh = mjnav.make_env("medium", world_seeds=seeds[1:])
    with render.EpisodeRenderer(fresh, "top", W, H) as renderer:
        frame_b_fresh = renderer.frame(fresh.reset())
    assert np.abs(frame_b.astype(int) - frame_b_fresh).max() <= 2


def test_top_view_shows_the_terrain():
    """Same robot, goal and (no) obstacles: flattening the heightfield changes the image."""
    render = _render_module()
    env = mjnav.make_env("high", world_seeds=[BENCHMARK_SEED_BASE], **EMPTY)
    timestep = env.reset()
    model = env.physics.model.ptr
    hid = env.physics.bind(env.task.arena.hfield).element_id
    adr, n = model.hfield_adr[hid], model.hfield_nrow[hid] * model.hfield_ncol[hid]
    with render.EpisodeRenderer(env, "top", W, H) as renderer:
        relief = renderer.frame(timestep)
        heights = model.hfield_data[adr:adr + n].copy()
        model.hfield_data[adr:adr + n] = 0.5
        renderer.upload_terrain()
        flat = renderer.frame(timestep)
        model.hfield_data[adr:adr + n] = heights
    changed = np.abs(relief.astype(int) - flat).max(axis=2) > 3
    assert changed.mean() > 0.05, "terrain relief should shade a good part of the arena"


def test_rendering_leaves_lidar_and_physics_unchanged():
    render = _render_module()
    actions = [0, 0, 1, 0, 2, 0, 0, 3]
    runs = []
    for rendered in (False, True):
        env = mjnav.make_env("medium", world_seeds=[BENCHMARK_SEED_BASE + 4])
        terrain_id = env.physics.bind(env.task.arena.terrain).element_id
        alpha = float(env.physics.model.ptr.geom_rgba[terrain_id, 3])
        renderer = render.EpisodeRenderer(env, "both", W, H) if rendered else None
        timestep = env.reset()
        scans, poses = [], []
        for a in actions:
            if renderer is not None:
                renderer.frame(timestep)
                assert env.physics.model.ptr.geom_rgba[terrain_id, 3] == alpha
            timestep = env.step(a)
            scans.append(np.array(timestep.observation["lidar"]))
            poses.append(np.array(timestep.observation["pose"]))
        if renderer is not None:
            renderer.close()
        runs.append((np.stack(scans), np.stack(poses)))
    assert alpha == 0.0  # the default tiers hide the ground from the LiDAR
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


@pytest.mark.parametrize("bad, message", [
    ("missing_dir/clip.mp4", "does not exist"),
    ("clip.avi", ".mp4"),
    ("", "file name"),
])
def test_bad_output_paths_are_clear_errors(tmp_path, bad, message):
    render = _render_module()
    path = tmp_path / bad if bad else bad
    with pytest.raises(MjnavError, match=message):
        # Raised before the episode runs: no env is needed.
        render.record_episode_video(None, forward_policy, path, progress=False)


def test_output_path_that_is_a_directory(tmp_path):
    render = _render_module()
    folder = tmp_path / "video.mp4"
    folder.mkdir()
    with pytest.raises(MjnavError, match="is a directory"):
        render.check_video_path(folder)


def test_unknown_view_and_bad_sizes_are_clear_errors(tmp_path):
    render = _render_module()
    with pytest.raises(MjnavError, match="unknown view 'side'.*chase, top, both"):
        render.EpisodeVideo(tmp_path / "x.mp4", view="side")
    with pytest.raises(MjnavError, match="even"):
        render.EpisodeVideo(tmp_path / "x.mp4", width=161)
    with pytest.raises(MjnavError, match="fps"):
        render.EpisodeVideo(tmp_path / "x.mp4", fps=0)


def test_cli_errors(tmp_path, capsys):
    from mjnav.cli import main

    code = main(["render", "--agent", "dqn", "--out", str(tmp_path / "nope" / "x.mp4")])
    assert code == 2
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["render", "--agent", "dqn", "--out", str(tmp_path / "x.mp4"), "--view", "side"])
    assert exit_info.value.code == 2
    assert "invalid choice: 'side'" in capsys.readouterr().err


def test_missing_egl_names_the_packages(monkeypatch):
    render = _render_module()

    class NoDisplay:
        def __init__(self, *args):
            raise ImportError("Cannot initialize a EGL device display")

    monkeypatch.setattr(render, "_gl_context_class", lambda: ("egl", NoDisplay))
    env = mjnav.make_env("low", world_seeds=[1], max_steps=2)
    with pytest.raises(MjnavError, match="libegl1 libegl-mesa0 libgl1-mesa-dri libgles2"):
        render.EpisodeRenderer(env, "top", W, H)


def test_bench_video_arguments(tmp_path):
    render = _render_module()
    parser = argparse.ArgumentParser()
    render.add_video_arguments(parser)
    assert render.videos_requested(parser.parse_args([])) == 0
    args = parser.parse_args(["--video-dir", str(tmp_path / "videos"), "--videos", "2"])
    assert render.videos_requested(args) == 2 and (tmp_path / "videos").is_dir()
    assert render.videos_requested(parser.parse_args(["--video-dir", str(tmp_path)])) == 1
    with pytest.raises(MjnavError, match="--video-dir"):
        render.videos_requested(parser.parse_args(["--videos", "3"]))
    path = render.bench_video_path(tmp_path, "high", "agents/my dqn.pt", 3)
    assert path.name == "high_my_dqn_ep003.mp4"
    assert render.bench_episode_video(args, "high", "dqn", 2) is None
    video = render.bench_episode_video(args, "high", "dqn", 1)
    assert video is not None and video.path.name == "high_dqn_ep001.mp4"


def test_cli_render_writes_a_video(tmp_path, monkeypatch, capsys):
    """``mjnav render`` end to end with a shipped agent, episodes cut to 4 steps."""
    pytest.importorskip("mjnav.agents.registry")
    import mjnav.envs.dm
    from mjnav.cli import main

    real_make_env = mjnav.envs.dm.make_env
    monkeypatch.setattr(mjnav.envs.dm, "make_env", lambda tier, **kw: real_make_env(tier, max_steps=4, **kw))
    out = tmp_path / "low.mp4"
    code = main(["render", "--tier", "low", "--agent", "reactive", "--episode", "0", "--out", str(out),
                 "--view", "top", "--width", str(W), "--height", str(H), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    from mjnav.tools.render import held_out_world_seeds
    assert f"world seed {held_out_world_seeds('low', 1)[0]}" in capsys.readouterr().out
    meta, frames = _read_video(out)
    assert meta["size"] == (W, H) and len(frames) == 5 + 10


def test_record_videos_for_bench(tmp_path):
    render = _render_module()
    parser = argparse.ArgumentParser()
    render.add_video_arguments(parser)
    args = parser.parse_args(["--video-dir", str(tmp_path), "--videos", "1", "--video-view", "chase"])
    summaries = render.record_videos_for_bench(args, "low", "forward", forward_policy, max_steps=2)
    assert [s["record"]["world_seed"] for s in summaries] == render.held_out_world_seeds("low", 1)
    assert (tmp_path / "low_forward_ep000.mp4").is_file()
