"""``mjnav render``: one held-out episode of an agent, written as an MP4.

Example: ``mjnav render --tier high --agent dqn --episode 0 --out high.mp4``.
Held-out episode i is the i-th episode of the tier's published set (world seeds
counting up from ``BENCHMARK_SEED_BASE``), as in ``mjnav bench``; ``--seed N`` picks
any world seed instead. The CLI has already set ``MUJOCO_GL=egl`` (unless the user
set it) before this module imports mujoco.
"""

from __future__ import annotations

from mjnav.commands.video_options import held_out_world_seeds
from mjnav.agents.contract import agent_observations
from mjnav.envs.dm import check_seed, make_env
from mjnav.errors import MjnavError
from mjnav.eval.rollout import load_agent_guarded
from mjnav.eval.episodes import load_episode_set
from mjnav.eval.rollout import DEFAULT_AGENT_STEP_TIMEOUT_S, check_step_timeout
from mjnav.sim.tiers import TIERS, resolve_tier
from mjnav.tools.gl import gl_backend
from mjnav.tools.scene import DEFAULT_HEIGHT, DEFAULT_WIDTH, VIEWS, check_frame_size, check_view
from mjnav.tools.video import check_video_path, record_episode_video


def add_parser(sub) -> None:
    """Register ``mjnav render``."""
    p = sub.add_parser("render", help="write an MP4 of one episode (headless, EGL)",
                       description="Run one held-out episode of an agent and write an MP4: a chase view "
                                   "and a top-down view with goal, LiDAR, trail, step and outcome.")
    p.add_argument("--tier", default="high",
                   help=f"tier: {', '.join(TIERS)} (newest version) or a versioned id such as high-v1 (default high)")
    p.add_argument("--agent", required=True,
                   help="any agent mjnav bench accepts: astar, qlearning, reactive, dqn, astar-oracle, "
                        "dqn@WEIGHTS.pt, or a plug-in 'package.module:factory'")
    p.add_argument("--episode", type=int, default=0,
                   help="held-out episode index, as in mjnav bench (default 0)")
    p.add_argument("--seed", type=int, default=None, help="world seed to use instead of a held-out episode")
    p.add_argument("--out", required=True, help="output .mp4 file (its directory must exist)")
    p.add_argument("--view", default="both", choices=VIEWS,
                   help="chase (behind the robot), top (whole arena) or both side by side (default)")
    p.add_argument("--width", type=int, default=DEFAULT_WIDTH,
                   help=f"width of one view in pixels (default {DEFAULT_WIDTH}; 'both' is twice as wide)")
    p.add_argument("--height", type=int, default=DEFAULT_HEIGHT,
                   help=f"view height in pixels (default {DEFAULT_HEIGHT})")
    p.add_argument("--fps", type=float, default=None, help="frames per second (default 1 / control period)")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="hide the progress bar")
    p.add_argument("--agent-step-timeout", default=str(DEFAULT_AGENT_STEP_TIMEOUT_S), metavar="SECONDS",
                   help=f"fail when the agent takes longer than this on one step "
                        f"(default {DEFAULT_AGENT_STEP_TIMEOUT_S:g}; 0: no limit)")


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
