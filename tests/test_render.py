"""Headless video: clips render through EGL, frames show the world, errors are clear.

Small frames (160x120) and short episodes keep this cheap on a CPU through Mesa.
``tests/conftest.py`` sets ``MUJOCO_GL=egl`` before mujoco is imported.
"""

from __future__ import annotations

import argparse

import imageio_ffmpeg
import mujoco
import numpy as np
import pytest
import torch

import mjnav
import mjnav.commands.render_impl
from mjnav.cli import main
from mjnav.commands.video_options import (add_video_arguments, bench_episode_video, bench_video_path,
                                          held_out_world_seeds, record_videos_for_bench, videos_requested)
from mjnav.errors import MjnavError
from mjnav.seeds import BENCHMARK_SEED_BASE
from mjnav.tools.gl import EGL_PACKAGES
from mjnav.tools.scene import EpisodeRenderer
from mjnav.tools.video import EpisodeVideo, check_video_path, record_episode_video

W, H = 160, 120
EMPTY = dict(n_static=0, n_moving=0, n_debris_patches=0, n_passages=0, n_chicanes=0)


def forward_policy(td):
    """Always drive forward."""
    td["action"] = torch.tensor(0)
    return td


def _read_video(path):
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader]
    return meta, frames


def test_short_clip_renders_headless(tmp_path):
    env = mjnav.make_env("low", world_seeds=[BENCHMARK_SEED_BASE], max_steps=6)
    out = tmp_path / "clip.mp4"
    summary = record_episode_video(env, forward_policy, out, view="both", width=W, height=H,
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
    env = mjnav.make_env("low", world_seeds=[BENCHMARK_SEED_BASE + 1], max_steps=20)
    timestep = env.reset()
    with EpisodeRenderer(env, "chase", W, H) as renderer:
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
    seeds = [BENCHMARK_SEED_BASE + 2, BENCHMARK_SEED_BASE + 3]
    env = mjnav.make_env("medium", world_seeds=seeds)
    with EpisodeRenderer(env, "top", W, H) as renderer:
        frame_a = renderer.frame(env.reset())
        frame_b = renderer.frame(env.reset())
    assert np.abs(frame_a.astype(int) - frame_b).mean() > 2.0
    fresh = mjnav.make_env("medium", world_seeds=seeds[1:])
    with EpisodeRenderer(fresh, "top", W, H) as renderer:
        frame_b_fresh = renderer.frame(fresh.reset())
    assert np.abs(frame_b.astype(int) - frame_b_fresh).max() <= 2


def test_renderer_made_before_the_first_reset_draws_the_live_model():
    """dm_control compiles a new model at the first reset; the renderer must draw that one."""
    env = mjnav.make_env("high", world_seeds=[BENCHMARK_SEED_BASE])
    early = EpisodeRenderer(env, "top", W, H)
    timestep = env.reset()
    with early, EpisodeRenderer(env, "top", W, H) as late:
        assert np.abs(early.frame(timestep).astype(int) - late.frame(timestep)).max() <= 2


def test_renderers_open_at_once_keep_their_own_terrain():
    """Each renderer uploads a new world's heightfield into its own GL context, even
    when another renderer drew last; the chase view shows the uploaded heightfield."""
    seeds = [BENCHMARK_SEED_BASE + 2, BENCHMARK_SEED_BASE + 3]
    env_a = mjnav.make_env("medium", world_seeds=seeds)
    env_b = mjnav.make_env("medium", world_seeds=[BENCHMARK_SEED_BASE + 4])
    with EpisodeRenderer(env_a, "chase", W, H) as renderer_a, EpisodeRenderer(env_b, "chase", W, H) as renderer_b:
        renderer_a.frame(env_a.reset())
        renderer_b.frame(env_b.reset())
        second_world = renderer_a.frame(env_a.reset())
    fresh = mjnav.make_env("medium", world_seeds=seeds[1:])
    timestep = fresh.reset()
    with EpisodeRenderer(fresh, "chase", W, H) as alone:
        second_world_alone = alone.frame(timestep)
    assert np.abs(second_world.astype(int) - second_world_alone).max() <= 2


def test_view_larger_than_the_offscreen_buffer_is_a_clear_error():
    env = mjnav.make_env("low", world_seeds=[1], max_steps=2)
    with pytest.raises(MjnavError, match="offscreen buffer"):
        EpisodeRenderer(env, "top", 4096, H)


@pytest.mark.parametrize("tier", ["high-v1", "high"])
def test_top_view_shows_the_terrain(tier):
    """Same robot, goal and (no) obstacles: flattening the heightfield changes the image
    (v1: the height tiles; v2: the map shaded from the heightfield the physics has)."""
    env = mjnav.make_env(tier, world_seeds=[BENCHMARK_SEED_BASE], **EMPTY)
    timestep = env.reset()
    model = env.physics.model.ptr
    hid = env.physics.bind(env.task.arena.hfield).element_id
    adr, n = model.hfield_adr[hid], model.hfield_nrow[hid] * model.hfield_ncol[hid]
    with EpisodeRenderer(env, "top", W, H) as renderer:
        relief = renderer.frame(timestep)
        heights = model.hfield_data[adr:adr + n].copy()
        model.hfield_data[adr:adr + n] = 0.5
        renderer.upload_terrain()
        flat = renderer.frame(timestep)
        model.hfield_data[adr:adr + n] = heights
    changed = np.abs(relief.astype(int) - flat).max(axis=2) > 3
    assert changed.mean() > 0.05, "terrain relief should shade a good part of the arena"


def test_rendering_leaves_lidar_and_physics_unchanged():
    actions = [0, 0, 1, 0, 2, 0, 0, 3]
    runs = []
    for rendered in (False, True):
        env = mjnav.make_env("medium", world_seeds=[BENCHMARK_SEED_BASE + 4])
        # Made before the reset, which compiles the model the episode runs on.
        renderer = EpisodeRenderer(env, "both", W, H) if rendered else None
        timestep = env.reset()
        terrain_id = env.physics.bind(env.task.arena.terrain).element_id
        alpha = float(env.physics.model.ptr.geom_rgba[terrain_id, 3])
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
    path = tmp_path / bad if bad else bad
    with pytest.raises(MjnavError, match=message):
        # Raised before the episode runs: no env is needed.
        record_episode_video(None, forward_policy, path, progress=False)


def test_output_path_that_is_a_directory(tmp_path):
    folder = tmp_path / "video.mp4"
    folder.mkdir()
    with pytest.raises(MjnavError, match="is a directory"):
        check_video_path(folder)


def test_unknown_view_and_bad_sizes_are_clear_errors(tmp_path):
    with pytest.raises(MjnavError, match="unknown view 'side'.*chase, top, both"):
        EpisodeVideo(tmp_path / "x.mp4", view="side")
    with pytest.raises(MjnavError, match="even"):
        EpisodeVideo(tmp_path / "x.mp4", width=161)
    with pytest.raises(MjnavError, match="fps"):
        EpisodeVideo(tmp_path / "x.mp4", fps=0)


def test_cli_errors(tmp_path, capsys):
    code = main(["render", "--agent", "dqn", "--out", str(tmp_path / "nope" / "x.mp4")])
    assert code == 2
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["render", "--agent", "dqn", "--out", str(tmp_path / "x.mp4"), "--view", "side"])
    assert exit_info.value.code == 2
    assert "invalid choice: 'side'" in capsys.readouterr().err


def test_missing_egl_names_the_packages(monkeypatch):

    class NoDisplay:
        """Fails as mujoco.Renderer does when libEGL finds no display."""

        def __init__(self, *args, **kwargs):
            raise ImportError("Cannot initialize a EGL device display")

    monkeypatch.setattr(mujoco, "Renderer", NoDisplay)
    env = mjnav.make_env("low", world_seeds=[1], max_steps=2)
    with pytest.raises(MjnavError, match="libegl1 libegl-mesa0 libgl1-mesa-dri libgles2") as error:
        EpisodeRenderer(env, "top", W, H)
    assert EGL_PACKAGES in str(error.value) and "\n" not in str(error.value)


@pytest.mark.parametrize("value, message", [
    ("disable", "MUJOCO_GL='disable' cannot render offscreen"),
    # conftest.py set egl before mujoco loaded; mujoco.Renderer would still use EGL.
    ("osmesa", "set MUJOCO_GL before mujoco is imported"),
])
def test_unusable_mujoco_gl_is_a_clear_error(monkeypatch, value, message):
    monkeypatch.setenv("MUJOCO_GL", value)
    env = mjnav.make_env("low", world_seeds=[1], max_steps=2)
    with pytest.raises(MjnavError, match=message):
        EpisodeRenderer(env, "top", W, H)


def test_bench_video_arguments(tmp_path):
    parser = argparse.ArgumentParser()
    add_video_arguments(parser)
    assert videos_requested(parser.parse_args([])) == 0
    args = parser.parse_args(["--video-dir", str(tmp_path / "videos"), "--videos", "2"])
    assert videos_requested(args) == 2 and (tmp_path / "videos").is_dir()
    assert videos_requested(parser.parse_args(["--video-dir", str(tmp_path)])) == 1
    with pytest.raises(MjnavError, match="--video-dir"):
        videos_requested(parser.parse_args(["--videos", "3"]))
    path = bench_video_path(tmp_path, "high", "agents/my dqn.pt", 3)
    assert path.name == "high_my_dqn_ep003.mp4"
    assert bench_episode_video(args, "high", "dqn", 2) is None
    video = bench_episode_video(args, "high", "dqn", 1)
    assert video is not None and video.path.name == "high_dqn_ep001.mp4"


def test_cli_render_writes_a_video(tmp_path, monkeypatch, capsys):
    """``mjnav render`` end to end with a shipped agent, episodes cut to 4 steps."""
    real_make_env = mjnav.commands.render_impl.make_env
    monkeypatch.setattr(mjnav.commands.render_impl, "make_env",
                        lambda tier, **kw: real_make_env(tier, max_steps=4, **kw))
    out = tmp_path / "low.mp4"
    code = main(["render", "--tier", "low", "--agent", "reactive", "--episode", "0", "--out", str(out),
                 "--view", "top", "--width", str(W), "--height", str(H), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    assert f"world seed {held_out_world_seeds('low', 1)[0]}" in capsys.readouterr().out
    meta, frames = _read_video(out)
    assert meta["size"] == (W, H) and len(frames) == 5 + 10


def test_record_videos_for_bench(tmp_path):
    parser = argparse.ArgumentParser()
    add_video_arguments(parser)
    args = parser.parse_args(["--video-dir", str(tmp_path), "--videos", "1", "--video-view", "chase"])
    summaries = record_videos_for_bench(args, "low", "forward", forward_policy, max_steps=2)
    assert [s["record"]["world_seed"] for s in summaries] == held_out_world_seeds("low", 1)
    assert (tmp_path / "low_forward_ep000.mp4").is_file()
