"""``mjnav render``: one held-out episode of an agent, written as an MP4.

Example: ``mjnav render --tier high --agent dqn --episode 0 --out high.mp4``.
Held-out episode i is the i-th episode of the tier's published set (world seeds
counting up from ``BENCHMARK_SEED_BASE``), as in ``mjnav bench``; ``--seed N`` picks
any world seed instead. The parser loads no mujoco; the rendering is
:mod:`mjnav.commands.render_impl`, imported when the command runs.
"""

from __future__ import annotations

from mjnav.eval.agent_clock import DEFAULT_AGENT_STEP_TIMEOUT_S
from mjnav.sim.tiers import TIERS
from mjnav.tools.views import DEFAULT_HEIGHT, DEFAULT_WIDTH, VIEWS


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
    import mjnav.commands.render_impl as impl  # mujoco, torch: not at --help time

    return impl.run(args)
