"""What ``mjnav render`` does once its arguments are parsed (:func:`run`): the heavy half
of :mod:`mjnav.commands.render`, which imports this module only when the command runs.
The CLI has already set ``MUJOCO_GL=egl`` (unless the user set it) before this module
imports mujoco.
"""

from __future__ import annotations

from mjnav.commands.video_options import held_out_world_seeds
from mjnav.agents.contract import agent_observations
from mjnav.envs.dm import check_seed, make_env
from mjnav.errors import MjnavError
from mjnav.eval.rollout import load_agent_guarded
from mjnav.eval.episodes import load_episode_set
from mjnav.eval.rollout import check_step_timeout
from mjnav.sim.tiers import resolve_tier
from mjnav.tools.gl import gl_backend
from mjnav.tools.scene import check_frame_size, check_view
from mjnav.tools.video import check_video_path, record_episode_video


def run(args) -> int:
    """Record the episode and print a one-line summary."""
    resolve_tier(args.tier)
    # Cheap checks first, so a typo fails before an agent or a model loads.
    out = check_video_path(args.out, "--out")
    view = check_view(args.view)
    check_frame_size(args.width, args.height)
    step_timeout = check_step_timeout(args.agent_step_timeout, "--agent-step-timeout")
    gl_backend()  # a MUJOCO_GL that cannot render fails before the agent loads
    if args.seed is not None:
        world_seed = check_seed(args.seed, "--seed")
    else:
        size = len(load_episode_set(args.tier, verify=False).seeds)
        if not 0 <= args.episode < size:
            raise MjnavError(f"--episode must be in 0..{size - 1} (the held-out set of {args.tier}), "
                             f"got {args.episode}")
        world_seed = held_out_world_seeds(args.tier, args.episode + 1)[args.episode]
    policy = load_agent_guarded(args.agent, args.tier, step_timeout)
    agent_name = str(args.agent)
    env = make_env(args.tier, world_seeds=[world_seed], perception=agent_observations(policy, agent_name))
    summary = record_episode_video(env, policy, out, view=view, width=args.width, height=args.height,
                                   fps=args.fps, agent_name=agent_name, progress=args.progress,
                                   step_timeout=step_timeout)
    record = summary["record"]
    print(f"wrote {summary['path']}: {summary['frames']} frames ({summary['width']}x{summary['height']}, "
          f"{summary['fps']:g} fps); {record['outcome']} after {record['steps']} steps "
          f"({env.task.spec.id}, world seed {world_seed}); rendered {summary['render_fps']:.1f} frames/s via "
          f"{summary['backend']}")
    return 0
