"""Video options shared by the ``mjnav`` subcommands: flags, file names and the bench glue.

Not a subcommand: :mod:`mjnav.cli` loads only the modules named in its
``COMMANDS``. ``mjnav bench --video-dir DIR [--videos K]`` records the first K
held-out episodes of every agent on every tier as ``DIR/<tier>_<agent>_ep<NNN>.mp4``.
The flags themselves are :mod:`mjnav.commands.video_flags` (light, for ``--help``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Optional

from mjnav.agents.contract import agent_observations
from mjnav.commands.video_flags import add_video_arguments  # noqa: F401  (re-exported)
from mjnav.envs.dm import make_env
from mjnav.errors import MjnavError
from mjnav.io import check_output_dir
from mjnav.eval.episodes import load_episode_set
from mjnav.eval.rollout import DEFAULT_AGENT_STEP_TIMEOUT_S
from mjnav.tools.gl import gl_backend
from mjnav.tools.video import EpisodeVideo, record_episode_video


def videos_requested(args) -> int:
    """How many episodes per agent the parsed ``args`` ask to record (0: none).

    Validates the video options and creates ``--video-dir``; raises MjnavError
    for ``--videos`` without ``--video-dir``, a negative count, a ``--video-dir`` that
    is a file or cannot be created or written, or a ``MUJOCO_GL`` that cannot render.
    """
    video_dir, count = getattr(args, "video_dir", None), getattr(args, "videos", None)
    if video_dir is None:
        if count:
            raise MjnavError("--videos needs --video-dir DIR")
        return 0
    count = 1 if count is None else count
    if count < 0:
        raise MjnavError(f"--videos must be >= 0, got {count}")
    video_dir = check_output_dir(video_dir, "--video-dir")
    args.video_dir = video_dir  # absolute: an agent that changes directory does not move the videos
    try:
        video_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise MjnavError(f"cannot create --video-dir {str(video_dir)!r}: {e.strerror or e}") from None
    if not os.access(video_dir, os.W_OK | os.X_OK):
        raise MjnavError(f"--video-dir {str(video_dir)!r} is not writable")
    if count:
        gl_backend()  # a MUJOCO_GL that cannot render fails now, not after the bench
    return count


def bench_video_path(video_dir, tier: str, agent_name: str, episode: int) -> Path:
    """``DIR/<tier>_<agent>_ep<NNN>.mp4``, with the agent name made file-safe."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in Path(str(agent_name)).stem) or "agent"
    return Path(video_dir).expanduser() / f"{tier}_{safe}_ep{episode:03d}.mp4"


def bench_episode_video(args, tier: str, agent_name: str, episode: int) -> Optional[EpisodeVideo]:
    """An :class:`~mjnav.tools.video.EpisodeVideo` for held-out ``episode`` if the
    bench ``args`` ask for one (``episode < --videos``), else None. Use its
    ``on_step`` in ``run_episode``, so the video shows exactly the episode the
    bench scored::

        video = bench_episode_video(args, tier, name, i)
        with video or contextlib.nullcontext():
            record = run_episode(env, policy, name, on_step=video.on_step if video else None)
        if video:
            video.close()
    """
    if episode >= videos_requested(args):
        return None
    return EpisodeVideo(bench_video_path(args.video_dir, tier, agent_name, episode), view=args.video_view,
                        agent_name=agent_name, progress=False)


def held_out_world_seeds(tier: str, n: int) -> list[int]:
    """World seeds of held-out episodes 0..n-1 of ``tier``, exactly as ``mjnav bench``
    runs them (the tier's published set, see :func:`mjnav.eval.episodes.load_episode_set`).
    Raises MjnavError when the set is missing or has fewer than ``n`` episodes."""
    return list(load_episode_set(tier, n, verify=False).seeds)


def record_videos_for_bench(args, tier: str, agent_name: str, policy: Callable, **env_overrides) -> list[dict]:
    """Record the first ``--videos`` held-out episodes of one agent on one tier.

    Runs each episode afresh (the world seeds of :func:`held_out_world_seeds`, as the
    bench does) in its own environment, so the bench loop needs no changes; for a policy
    that acts deterministically these are the episodes the bench scored.
    ``env_overrides`` go to ``make_env``. Returns one summary per video (see
    :func:`~mjnav.tools.video.record_episode_video`); an empty list when the args ask
    for none.
    """
    count = videos_requested(args)
    if not count:
        return []
    step_timeout = getattr(args, "agent_step_timeout", DEFAULT_AGENT_STEP_TIMEOUT_S)
    summaries = []
    for i, seed in enumerate(held_out_world_seeds(tier, count)):
        env = make_env(tier, world_seeds=[seed], perception=agent_observations(policy, agent_name), **env_overrides)
        summaries.append(record_episode_video(
            env, policy, bench_video_path(args.video_dir, tier, agent_name, i), view=args.video_view,
            agent_name=agent_name, progress=False, step_timeout=step_timeout))
    return summaries
