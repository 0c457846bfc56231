"""``mjnav bench``: evaluate agents on the held-out episode sets and print Table 2
(with the other failure counts, stuck included, and the physics statistics).

The parser is built without loading torch, the simulator or matplotlib; the work is
:mod:`mjnav.commands.bench_impl`, imported when the command runs."""

from __future__ import annotations

from mjnav.commands.video_flags import add_video_arguments
from mjnav.eval.agent_clock import DEFAULT_AGENT_STEP_TIMEOUT_S
from mjnav.eval.ray_backend import INSTALL_HINT
from mjnav.sim.tiers import TIER_HELP


def add_parser(subparsers) -> None:
    """Register ``mjnav bench``."""
    p = subparsers.add_parser(
        "bench", help="evaluate agents on the held-out episodes (the paper's Table 2)",
        description="Evaluate agents on a tier's versioned held-out episode set and print a table like "
                    "the paper's Table 2. Agents: astar, qlearning, reactive, dqn-paper, dqn, astar-oracle (privileged: "
                    "it sees the movers' future positions, a ceiling for context), dqn@WEIGHTS.pt (e.g. a "
                    "training run's checkpoint/best.pt), or a plug-in 'package.module:factory'.")
    p.add_argument("--tier", default="high", help=f"{TIER_HELP} (default: high, the newest version)")
    p.add_argument("--agents", default=None,
                   help="comma-separated agents (default: every shipped agent that is available)")
    p.add_argument("--agent", dest="agents_single", default=None, help="one agent (same as --agents NAME)")
    p.add_argument("--episodes", default=None, help="evaluate the first N episodes of each set (default: all)")
    p.add_argument("--json", default=None,
                   help="write aggregate results and per-episode records to this file (its directory must exist)")
    p.add_argument("--plot", default=None,
                   help="write bar charts of SR, SPL, collisions, time, tip-overs, stuck episodes, timeouts, "
                        "max roll and pitch, wheel slip and energy to this .png, .pdf, .svg, ... file "
                        "(its directory must exist)")
    p.add_argument("--report", default=None, metavar="DIR",
                   help="write a self-contained HTML report into DIR (DIR/index.html: tables, plot, outcomes, every "
                   "episode, top views of the failed episodes, the videos); created if missing")
    p.add_argument("--workers", default=None,
                   help="processes (or Ray CPUs) to spread the episodes over (default: one per core; with "
                        "--address, every CPU of the cluster); the records are the same for any count")
    p.add_argument("--backend", default="process", metavar="{process,ray}",
                   help="process: a pool of local processes (default); ray: Ray tasks, on a local Ray runtime "
                        f"or the cluster at --address (needs the extra: {INSTALL_HINT})")
    p.add_argument("--address", default=None, metavar="HOST:PORT",
                   help="with --backend ray, join the Ray cluster whose head is there (`ray start --head`; "
                        "port 6379 by default) instead of starting a local runtime")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--agent-step-timeout", default=str(DEFAULT_AGENT_STEP_TIMEOUT_S), metavar="SECONDS",
                   help=f"fail when an agent takes longer than this on one step "
                        f"(default {DEFAULT_AGENT_STEP_TIMEOUT_S:g}; 0: no limit)")
    add_video_arguments(p)


def run(args) -> int:
    """Run the bench and print the tables."""
    import mjnav.commands.bench_impl as impl  # torch, mujoco, matplotlib: not at --help time

    return impl.run(args)
